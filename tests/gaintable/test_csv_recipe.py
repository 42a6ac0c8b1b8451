"""Issue 14, finding 5: the gain-table CSV reads as numbers with the one pandas call shown."""

import math
import re
from pathlib import Path

import pytest

from swashlab.design.gaintable.table import export_table, load_table
from swashlab.design.study.run import run_study
from swashlab.design.study.schema import Study, load_study

ROOT = Path(__file__).resolve().parents[2]


def test_documented_pandas_call_reads_the_csv_as_numbers_with_units(tmp_path):
    pd = pytest.importorskip("pandas")
    doc = (ROOT / "docs" / "gain-tables.md").read_text(encoding="utf-8")
    recipe = re.search(r"pd\.read_csv\(path, [^)]*\)", doc)
    assert recipe, "docs/gain-tables.md shows no pandas call"
    data = load_study(ROOT / "studies" / "max-bandwidth.toml").to_dict()
    data["study"]["results"] = str(tmp_path / "study")
    data["optimizer"] = {"method": "none"}
    data.pop("compare", None)
    run_study(Study.from_dict(data))
    path = export_table(tmp_path / "study", "csv")
    frame = eval(recipe[0], {"pd": pd, "path": path})  # the docs' call, verbatim
    table = load_table(path)
    (row,) = table["rows"]
    assert len(frame) == 1
    for column, unit in table["units"].items():
        value = frame[(column, unit)].iloc[0]
        expected = row[column]
        if isinstance(expected, float):
            assert frame[(column, unit)].dtype.kind == "f", column
            assert value == expected or (math.isnan(value) and math.isnan(expected)), column
