"""The structure of a gain-table record, checked before the table is trusted.

A table file (CSV, JSON or MAT, read by :mod:`.table`) becomes one record; :func:`check_record`
validates it with pydantic, as the study files are, and turns the first problem into one line
``<file>: <field>: <problem>``: another format or version, an empty table, a section of the
wrong type, a row without a column, or a plant or controller value the models refuse.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from swashlab.design.limits import MAX_SCHEDULE_POINTS
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.study.validation import dotted, error_message, parameter_message, short
from swashlab.models.errors import FileError
from swashlab.models.parameters import PlantParameters

__all__ = ["FORMAT", "FORMAT_VERSION", "check_record"]

FORMAT = "swashlab-gain-table"
FORMAT_VERSION = 1


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)


class _Variable(_Open):
    column: str
    parameter: str
    target: Literal["plant", "controller"]


class _Metric(_Open):
    column: str
    metric: str


class _Schedule(_Open):
    variable: str


class _Record(_Open):
    format: str
    format_version: Any
    schedule: _Schedule | None
    model: Literal["2mass", "3mass"]
    structure: dict[str, Any]
    parameters: dict[str, float]
    controller: dict[str, float]
    variables: list[_Variable]
    metrics: list[_Metric] = Field(default_factory=list)
    columns: list[str] = Field(min_length=1)
    rows: list[dict[str, Any]] = Field(max_length=MAX_SCHEDULE_POINTS)
    study: dict[str, Any]


def _first_problem(record: Mapping[str, Any]) -> tuple[str, str] | None:
    if record.get("format") != FORMAT:
        return "format", f"not a swashlab gain table (format {short(record.get('format'))})"
    version = record.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool) or not isinstance(version, int):
        return "format_version", f"version {short(version)} is not supported; expected " + str(
            FORMAT_VERSION
        )
    try:
        head = _Record.model_validate(dict(record))
    except ValidationError as exc:
        loc, message = error_message(exc.errors()[0])
        return dotted(loc), message
    if not head.rows:
        return "rows", "the table is empty (no rows)"
    columns = set(head.columns)
    needed = [v.column for v in head.variables] + [m.column for m in head.metrics]
    if head.schedule is not None:
        needed.append(head.schedule.variable)
    for name in [*needed, "stable", "feasible"]:
        if name not in columns:
            return "columns", f"missing column {name!r}"
    for i, row in enumerate(head.rows):
        for name in ("stable", "feasible"):
            if not isinstance(row.get(name), bool | int | float | str):
                return f"rows[{i}].{name}", f"must be true or false, got {short(row.get(name))}"
    for section, build in (
        ("parameters", PlantParameters),
        ("structure", ControllerStructure),
        ("controller", ControllerParameters),
    ):
        try:
            build(**getattr(head, section))
        except (TypeError, ValueError) as exc:
            name, problem = parameter_message(exc) if isinstance(exc, ValueError) else ("", "")
            return (f"{section}.{name}" if name else section), problem or str(exc)
    return None


def check_record(record: Any, source: str) -> None:
    """Raise one :class:`FileError` naming ``source`` if ``record`` is not a usable table."""
    if not isinstance(record, Mapping):
        raise FileError(source, "", f"a gain table must be a JSON object, got {short(record)}")
    problem = _first_problem(record)
    if problem is not None:
        raise FileError(source, *problem)
