"""The designs a report compares: each record's best design and the thesis strategies.

One :class:`Entry` per design carries its flat metrics, so the tables, the Bode figure and the
Pareto plot all read the same numbers.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.strategies import Strategy, strategies
from swashlab.design.report.reading import (
    flat_metrics,
    normalise,
    num,
    record_name,
    record_study,
    rotor_output,
    strategy_label,
)
from swashlab.design.study.run import design_from_dict
from swashlab.models import PlantParameters

__all__ = ["Entry", "best_entries", "thesis_strategy_entries"]


_STRATEGY_FIELDS = {  # thesis-strategy row key -> key of the flat metrics
    "bandwidth_hz": "{out}.bandwidth_hz",
    "upper_bandwidth_hz": "{out}.upper_bandwidth_hz",
    "peak_db": "{out}.peak_db",
    "peak_hz": "{out}.peak_hz",
    "cylinder_bandwidth_hz": "x_p.bandwidth_hz",
    "phase_margin_deg": "phase_margin_deg",
}


@dataclass
class Entry:
    """One design of the comparison table."""

    label: str
    kind: str  # "best" | "uncontrolled" | "strategy"
    record: str
    metrics: dict[str, float | bool | None]
    row: dict | None = None
    strategy: Strategy | None = None
    design: Design | None = None
    short: str = ""  # the Bode legend's label


def thesis_strategy_entries(record: dict) -> list[Entry]:
    """The thesis strategies of ``record`` (or the uncontrolled FCA alone when it has none).

    The numbers stored in the record's rows are used as they are, with the row's full
    ``evaluation`` (phase at 10 Hz, step response, gain margin, usage); a row without one (an
    older record) is re-evaluated from the record's parameters with the installed swashlab.
    """
    kind, params = record["model"], PlantParameters(**record["parameters"])
    items = strategies(kind, params)
    rows = record.get("thesis_strategies") or []
    out = []
    for i, s in enumerate(items):
        row = next((r for r in rows if r["strategy"] == s.name and r.get("sca") == s.sca), None)
        if rows and row is None:
            continue
        if not rows and i > 0:
            break  # no strategies in the record: the uncontrolled FCA only
        stored = row.get("evaluation") if row is not None else None
        m = flat_metrics(stored if stored else _evaluated(s.design))
        if row is not None:
            m["stable"] = bool(row.get("stable"))
            for key, target in _STRATEGY_FIELDS.items():
                value = num(row.get(key))
                if value is not None:
                    m[target.format(out=rotor_output(record))] = value
        baseline = s.f2_f1 == 0.0 and s.sca == "none"
        label = (
            "uncontrolled FCA (no control, f2/f1 = 0, no SCA)"
            if baseline
            else strategy_label(row or {"strategy": s.name, "f2_f1": s.f2_f1, "sca": s.sca})
        )
        short = "uncontrolled FCA" if baseline else f"f2/f1 = {s.f2_f1:g}, SCA {s.sca}"
        out.append(
            Entry(
                label,
                "uncontrolled" if baseline else "strategy",
                record_name(record),
                m,
                row,
                s,
                s.design,
                short,
            )
        )
    out.sort(key=lambda e: e.kind != "uncontrolled")
    return out


@functools.lru_cache(maxsize=64)
def _evaluated(design: Design) -> dict:
    """``evaluate(design)`` as plain JSON (cached: strategies recur across reports)."""
    return normalise(evaluate(design).to_dict())


def best_entries(records: Sequence[dict]) -> list[Entry]:
    """The best design of each record that has one, as a compared entry."""
    out = []
    for r in records:
        best = r.get("best")
        if not best:
            continue
        out.append(
            Entry(
                f"best: {record_name(r)} ({best.get('source', '?')})",
                "best",
                record_name(r),
                flat_metrics(best.get("evaluation")),
                None,
                None,
                _best_design(r),
                f"best: {record_name(r)}",
            )
        )
    return out


def _best_design(record: dict) -> Design:
    """The best design, from ``best.design`` or (older records) the record's parts."""
    best = record["best"]
    if best.get("design"):
        return design_from_dict(best["design"])
    values = best.get("variables") or {}
    plant = {k: v for k, v in values.items() if k in PlantParameters.names()}
    controller = {k: v for k, v in values.items() if k not in plant}
    return Design(
        record["model"],
        PlantParameters(**{**record["parameters"], **plant}),
        ControllerStructure(**record_study(record).get("structure", {})),
        ControllerParameters(**{**record["controller"], **controller}),
    )
