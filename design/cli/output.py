"""Printing results: aligned text tables or JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from swashlab.design.records import to_jsonable

if TYPE_CHECKING:  # a type only: importing it would load CasADi before a refusal
    from swashlab.models.linear import StateSpaceData

__all__ = ["MISSING", "SIGNAL_FIELDS", "number", "print_json", "state_space_data", "table"]

SIGNAL_FIELDS = ("name", "unit", "description", "scale")

MISSING = "–"
"""How every table prints a figure a design does not have (no SCA, no feedback actuator): the
report's mark for it, never ``nan``."""


def number(value: float | None, spec: str, scale: float = 1.0) -> str:
    """``value * scale`` formatted with ``spec``, or :data:`MISSING` for None or nan."""
    if value is None or math.isnan(value):
        return MISSING
    return f"{value * scale:{spec}}"


def print_json(data: Any) -> None:
    """``data`` as indented JSON on stdout (non-finite numbers and arrays made JSON-able)."""
    print(json.dumps(to_jsonable(data), indent=2))


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A left-aligned text table."""
    cells = [[str(h) for h in headers]] + [[_cell(v) for v in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(line.rstrip() for line in lines)


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return number(value, ".6g")
    return str(value)


def state_space_data(
    ss: StateSpaceData,
    state_fields: Sequence[str] = SIGNAL_FIELDS,
    signal_fields: Sequence[str] = ("name", "unit"),
) -> dict[str, Any]:
    """A, B, C, D with the named fields of the states and of the inputs and outputs."""

    def fields(group, names: Sequence[str]) -> list[dict[str, Any]]:
        return [{name: getattr(s, name) for name in names} for s in group]

    return {
        "states": fields(ss.states, state_fields),
        "inputs": fields(ss.inputs, signal_fields),
        "outputs": fields(ss.outputs, signal_fields),
        "A": ss.A,
        "B": ss.B,
        "C": ss.C,
        "D": ss.D,
    }
