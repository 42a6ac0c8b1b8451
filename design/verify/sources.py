"""The design to verify: the best design of a study file or of a result folder/file."""

from __future__ import annotations

from pathlib import Path

from swashlab.design.analysis.evaluation import Design
from swashlab.design.study.run import RESULT_FILE, design_from_dict, load_result
from swashlab.design.study.schema import load_study
from swashlab.models.errors import FileError, MissingFile

__all__ = ["best_design", "result_of"]


def result_of(source: str | Path) -> tuple[dict, str]:
    """(result record, label) of a study file (.toml), a results folder or a result.json."""
    path = Path(source)
    if not path.exists():
        raise MissingFile(str(path), "", "no such study file or result")
    if path.suffix == ".toml":
        study = load_study(path)
        return load_result(study.results_dir), str(path)
    folder = path if path.is_dir() else path.parent
    if not path.is_dir() and path.name != RESULT_FILE:
        raise FileError(str(path), "", f"expected a study file (.toml) or a {RESULT_FILE}")
    return load_result(folder), str(path)


def best_design(record: dict, label: str) -> Design:
    """The record's best design; a record without one is an error naming the file."""
    best = record.get("best")
    if not best or "design" not in best:
        raise FileError(label, "best", "the record has no best design to verify")
    try:
        return design_from_dict(best["design"])
    except (KeyError, TypeError) as exc:
        raise FileError(label, "best.design", f"not a design ({exc})") from None
