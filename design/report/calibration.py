"""The report's calibration section: one study on the default plant and on an identified one
(``[model] parameters = "FILE"``, e.g. from ``swashlab identify``), side by side — how far the
optimum, its variables and its constraints move when the model is calibrated.

Two records pair when their studies have the same model kind, structure, variables,
objectives and constraints and differ in their plant overrides; the one without overrides is
the default. A constraint is "active" within :data:`ACTIVE_FRACTION` of its limit.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from swashlab.design.report.document import Doc
from swashlab.design.report.reading import (
    fmt,
    metric_format,
    metric_unit,
    num,
    record_name,
    record_study,
)
from swashlab.models.parameters import thesis

__all__ = ["ACTIVE_FRACTION", "calibration_pairs", "calibration_rows", "calibration_section"]

ACTIVE_FRACTION = 0.01
"""A constraint within 1 % of its limit (relative) is reported as active."""


def _signature(record: dict) -> str:
    s = record_study(record)
    model = s.get("model") or {}
    keep = {
        "kind": model.get("kind"),
        "hydraulics": model.get("hydraulics"),
        "structure": s.get("structure"),
        "variables": s.get("variables"),
        "objectives": s.get("objectives"),
        "constraints": s.get("constraints"),
    }
    return json.dumps(keep, sort_keys=True, default=str)


def _overrides(record: dict) -> dict[str, float]:
    params = (record_study(record).get("model") or {}).get("parameters") or {}
    return params if isinstance(params, dict) else {}


def calibration_pairs(records: Sequence[dict]) -> list[tuple[dict, dict]]:
    """(default, calibrated) record pairs: same study but for the plant overrides."""
    pairs = []
    for r in records:
        if not _overrides(r) or not r.get("best"):
            continue
        for d in records:
            if d is not r and not _overrides(d) and d.get("best"):
                if _signature(d) == _signature(r):
                    pairs.append((d, r))
                    break
    return pairs


def _change(a: float | None, b: float | None) -> tuple[float | None, float | None]:
    if a is None or b is None:
        return None, None
    return b - a, ((b - a) / abs(a) if a else None)


def _limit(c: dict) -> tuple[str, float | None]:
    low, high = num(c.get("min")), num(c.get("max"))
    if high is not None:
        return f"≤ {fmt(high)}", high
    if low is not None:
        return f"≥ {fmt(low)}", low
    return "–", None


def _active(value: float | None, limit: float | None) -> bool:
    if value is None or limit is None:
        return False
    return math.isclose(value, limit, rel_tol=ACTIVE_FRACTION, abs_tol=1e-15)


def calibration_rows(default: dict, calibrated: dict) -> list[dict[str, Any]]:
    """One row per plant override, objective, variable and constraint: kind, name, the two
    values, the change (absolute and relative), the limit and whether each is active."""
    rows: list[dict[str, Any]] = []
    base = {**thesis().as_dict(), **_overrides(default)}
    for name, value in _overrides(calibrated).items():
        before = num(base.get(name))
        rows.append({"kind": "plant", "name": name, "default": before, "calibrated": num(value)})
    a, b = default["best"], calibrated["best"]
    for key in ("objectives", "variables"):
        for name, value in (b.get(key) or {}).items():
            before = num((a.get(key) or {}).get(name))
            rows.append(
                {"kind": key[:-1], "name": name, "default": before, "calibrated": num(value)}
            )
    before_c = {c["constraint"]: c for c in a.get("constraints") or []}
    for c in b.get("constraints") or []:
        d = before_c.get(c["constraint"], {})
        text, limit = _limit(c)
        _, limit_before = _limit(d) if d else ("–", None)
        va, vb = num(d.get("value")), num(c.get("value"))
        rows.append(
            {
                "kind": "constraint",
                "name": c["constraint"],
                "default": va,
                "calibrated": vb,
                "limit": text,
                "active_default": _active(va, limit_before),
                "active_calibrated": _active(vb, limit),
            }
        )
    for row in rows:
        row["change"], row["relative_change"] = _change(row["default"], row["calibrated"])
    return rows


def _value(row: dict, key: str) -> str:
    value = row[key]
    if row["kind"] == "plant" and value is None:
        return "default"
    spec = metric_format(row["name"]) if row["kind"] != "variable" else ".5g"
    return fmt(value, spec)


def calibration_section(doc: Doc, records: Sequence[dict]) -> list[dict[str, Any]]:
    """The side-by-side tables (nothing when no two records pair); the rows, for summaries."""
    pairs = calibration_pairs(records)
    if not pairs:
        return []
    doc.h(2, "Default vs identified plant")
    out: list[dict[str, Any]] = []
    for default, calibrated in pairs:
        rows = calibration_rows(default, calibrated)
        doc.h(3, f"{record_name(default)} → {record_name(calibrated)}")
        doc.p(
            "The same study (structure, variables, objectives, constraints) on the default "
            "plant and on the plant set given by `[model] parameters` (values that are design "
            "variables stay the study's). A constraint is *active* within "
            f"{ACTIVE_FRACTION:.0%} of its limit."
        )
        table = []
        for row in rows:
            unit = metric_unit(row["name"]) if row["kind"] != "plant" else ""
            relative = row["relative_change"]
            active = ""
            if row["kind"] == "constraint":
                flags = [
                    label
                    for label, key in (
                        ("default", "active_default"),
                        ("identified", "active_calibrated"),
                    )
                    if row[key]
                ]
                active = ", ".join(flags)
            table.append(
                [
                    row["kind"],
                    row["name"],
                    _value(row, "default"),
                    _value(row, "calibrated"),
                    "–" if row["change"] is None else fmt(row["change"], ".3g"),
                    "–" if relative is None else f"{relative:+.1%}",
                    row.get("limit", ""),
                    active,
                    unit or "",
                ]
            )
        doc.table(
            ["", "name", "default", "identified", "change", "relative", "limit", "active", "unit"],
            table,
        )
        moved = [
            r
            for r in rows
            if r["kind"] == "constraint" and r.get("active_default") != r.get("active_calibrated")
        ]
        objective = next((r for r in rows if r["kind"] == "objective"), None)
        summary = []
        if objective is not None and objective["relative_change"] is not None:
            summary.append(
                f"the optimum {objective['name']} moves by {objective['relative_change']:+.2%}"
            )
        if moved:
            summary.append(
                "active constraints change: "
                + ", ".join(
                    f"{r['name']} ({'now' if r['active_calibrated'] else 'no longer'} active)"
                    for r in moved
                )
            )
        else:
            summary.append("the same constraints are active")
        doc.p("Calibrated: " + "; ".join(summary) + ".")
        out.append(
            {"default": record_name(default), "calibrated": record_name(calibrated), "rows": rows}
        )
    return out
