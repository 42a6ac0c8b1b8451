"""The fuzz suite's fixture: a one-row gain table in JSON, CSV and MAT."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

# Hypothesis's cache outside the working tree (it would write .hypothesis/ into the repo).
os.environ.setdefault(
    "HYPOTHESIS_STORAGE_DIRECTORY", str(Path(tempfile.gettempdir()) / "swashlab-hypothesis")
)

import pytest
from fuzzkit import STUDY


@pytest.fixture(scope="session")
def table_dir(tmp_path_factory) -> Path:
    """A folder with a one-row gain table (a study's best design) as JSON, CSV and MAT."""
    from swashlab.design.gaintable.table import export_table
    from swashlab.design.study.run import run_study
    from swashlab.design.study.schema import Study, load_study

    folder = tmp_path_factory.mktemp("table")
    data = load_study(STUDY).to_dict()
    data["study"]["results"] = str(folder / "study")
    data["optimizer"] = {"method": "none"}
    data.pop("compare", None)
    run_study(Study.from_dict(data))
    for fmt in ("json", "csv", "mat"):
        export_table(folder / "study", fmt, folder / f"table.{fmt}")
    return folder
