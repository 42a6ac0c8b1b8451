"""The key-metrics section: every record's best design beside the thesis strategies.

Three tables (frequency response, step response and loop margins, actuator usage against the
hardware limits); the same numbers are returned as the ``comparison`` rows of ``summary.json``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from swashlab.design.report.designs import Entry
from swashlab.design.report.document import Doc
from swashlab.design.report.reading import fmt, num, record_name, yes
from swashlab.design.study.schema import HARDWARE_LIMITS
from swashlab.models import PlantParameters

__all__ = ["metrics_section"]


def metrics_section(
    doc: Doc, records: Sequence[dict], entries: Sequence[Entry], reference: dict, bode: list[str]
) -> list[dict]:
    """The three tables and the Bode figure (``bode``: its labels); returns the summary rows."""
    doc.h(2, "Key metrics: the best design beside the thesis strategies")
    compared = [
        r
        for r in records
        if any("dominated_by_best" in row for row in r.get("thesis_strategies") or [])
    ]
    has_rows = bool(reference.get("thesis_strategies"))
    source = (
        f"Strategy rows are from the record of {record_name(reference)}"
        if has_rows
        else "No record compares the thesis strategies; the uncontrolled FCA is evaluated "
        f"from the parameters of {record_name(reference)}"
    )
    doc.p(
        f"{source}. Transfer functions are pilot input x_i → output of the closed loop, "
        "magnitudes relative to DC. Bandwidth: the first −3 dB crossing; −3 dB range: the "
        "frequency above which |G| stays below −3 dB. Usage: peaks for a 1 cm pilot sine "
        "at the rotor output's bandwidth and a 1 cm pilot step (linear model)."
    )
    if has_rows:
        doc.p(
            "Numbers stored in the record's strategy rows are used as they are; the others "
            "(phase at 10 Hz, step response, gain margin, usage) are re-evaluated from the "
            "record's parameters with the installed swashlab."
        )

    def dominated(e: Entry, r: dict) -> str:
        if e.row is not None and not e.metrics["stable"]:
            return "– (unstable)"
        return yes(_dominated_value(e, r))

    status_heads = ["design", "stable", "within physical limits"]
    status_heads += [f"dominated by best of {record_name(r)}" for r in compared]
    freq_heads = [
        h
        for o in ("x_R", "x_p")
        for h in (
            f"{o} bandwidth [Hz]",
            f"{o} −3 dB range [Hz]",
            f"{o} peak [dB @ Hz]",
            f"{o} phase @ 10 Hz [deg]",
        )
    ]
    params = PlantParameters(**reference["parameters"])
    limits = {k: f(params) for k, (_, f) in HARDWARE_LIMITS.items()}
    rows_a, rows_b, rows_c, summary = [], [], [], []
    for e in entries:
        m = e.metrics
        within = e.row.get("within_physical_limits") if e.row is not None else None
        if e.kind == "best":
            rec = next(r for r in records if record_name(r) == e.record)
            within = _best_within_limits(rec)
        if within and _any_over(m, limits):
            within = False  # a printed sine or 1 cm step figure above its hardware limit
        status = [e.label, yes(m["stable"]), yes(within), *[dominated(e, r) for r in compared]]
        freq = []
        for o in ("x_R", "x_p"):
            peak = (
                f"{fmt(m[f'{o}.peak_db'])} @ {fmt(m[f'{o}.peak_hz'])}"
                if m[f"{o}.peak_db"] is not None
                else "–"
            )
            freq += [
                fmt(m[f"{o}.bandwidth_hz"]),
                fmt(m[f"{o}.upper_bandwidth_hz"]),
                peak,
                fmt(m[f"{o}.phase_deg"], ".1f"),
            ]
        rows_a.append(status + freq)
        rows_b.append(
            [e.label]
            + [
                fmt(m[f"{o}.{k}"], spec)
                for o in ("x_R", "x_p")
                for k, spec in (
                    ("rise_time_s", ".3g"),
                    ("settling_time_s", ".3g"),
                    ("overshoot_pct", ".3g"),
                )
            ]
            + [fmt(m["phase_margin_deg"], ".1f"), fmt(m["gain_margin_db"], ".1f")]
        )
        rows_c.append(
            [e.label]
            + [
                _usage_cell(m[f"sine.{k}"], k, spec, scale, limits)
                for k, spec, scale in _USAGE_COLUMNS
            ]
            + [
                _usage_cell(m[f"step.{k}"], k, spec, scale, limits)
                for k, spec, scale in _USAGE_COLUMNS[1:4]
            ]
        )
        summary.append(
            {
                "design": e.label,
                "kind": e.kind,
                "record": e.record,
                "strategy": e.row.get("strategy") if e.row else None,
                "sca": e.row.get("sca") if e.row else None,
                "f2_f1": num(e.row.get("f2_f1")) if e.row else None,
                "within_physical_limits": within,
                "dominated_by_best": {record_name(r): _dominated_value(e, r) for r in compared}
                if e.kind != "best"
                else None,
                "metrics": dict(m),
            }
        )
    rows_c.append(
        [
            "hardware limit",
            "–",
            fmt(limits["valve_max_opening"], ".3g", 1e3),
            fmt(limits["pump_share"], ".4g"),
            fmt(limits["piston_half_stroke"], ".3g", 1e3),
            "–",
            fmt(limits["valve_max_opening"], ".3g", 1e3),
            fmt(limits["pump_share"], ".4g"),
            fmt(limits["piston_half_stroke"], ".3g", 1e3),
        ]
    )
    doc.h(3, "Frequency response")
    doc.table(status_heads + freq_heads, rows_a)
    doc.h(3, "Step response and loop margins")
    doc.table(
        ["design"]
        + [
            h
            for o in ("x_R", "x_p")
            for h in (f"{o} rise [s]", f"{o} settling [s]", f"{o} overshoot [%]")
        ]
        + ["phase margin [deg]", "gain margin [dB]"],
        rows_b,
    )
    doc.h(3, "Actuator usage")
    doc.table(
        [
            "design",
            "sine f [Hz]",
            "sine spool [mm]",
            "sine flow [L/min]",
            "sine piston travel [mm]",
            "sine SCA travel [mm]",
            "step spool [mm]",
            "step flow [L/min]",
            "step piston travel [mm]",
        ],
        rows_c,
    )
    doc.p(
        "**Bold (over)**: above its hardware limit (last row; a step's flow against the same "
        "one-FCA pump share as a sine's). The nonlinear rig's figures are in the verification "
        "section."
    )
    if bode:
        doc.image(
            "bode.png",
            "Bode plots x_i → x_p and x_i → x_R of the stable designs: " + "; ".join(bode) + ".",
        )
    return summary


_USAGE_LIMITS = {
    "spool_opening_m": "valve_max_opening",
    "flow_l_per_min": "pump_share",
    "piston_travel_m": "piston_half_stroke",
}
"""Usage column -> the hardware limit it is flagged against."""
LIMIT_RTOL = 1e-6
"""A figure on its limit to this fraction is not over it (IPOPT meets active constraints to
its tolerance, as the study's constraint check)."""


def _over(value, key: str, limits: dict[str, float]) -> bool:
    """Whether a usage figure is above the hardware limit of its column."""
    limit = limits.get(_USAGE_LIMITS.get(key, ""))
    x = num(value)
    return limit is not None and x is not None and math.isfinite(x) and x > limit * (1 + LIMIT_RTOL)


def _any_over(m: dict, limits: dict[str, float]) -> bool:
    """Whether any sine or step usage figure the usage table prints is over its limit."""
    return any(
        _over(m.get(f"{test}.{key}"), key, limits)
        for test in ("sine", "step")
        for key in _USAGE_LIMITS
    )


def _usage_cell(value, key: str, spec: str, scale: float, limits: dict[str, float]) -> str:
    """A usage figure as table text, bold and marked when above its hardware limit."""
    text = fmt(value, spec, scale)
    limit = limits.get(_USAGE_LIMITS.get(key, ""))
    x = num(value)
    if limit is not None and x is not None and math.isfinite(x) and x > limit * (1 + LIMIT_RTOL):
        return f"**{text}** (over)"
    return text


_USAGE_COLUMNS = (
    ("frequency_hz", ".4g", 1.0),
    ("spool_opening_m", ".3g", 1e3),
    ("flow_l_per_min", ".4g", 1.0),
    ("piston_travel_m", ".3g", 1e3),
    ("sca_travel_m", ".3g", 1e3),
)


def _dominated_value(e: Entry, record: dict) -> bool | None:
    if e.row is None:
        return None
    row = next(
        (
            x
            for x in record.get("thesis_strategies") or []
            if x["strategy"] == e.row["strategy"] and x.get("sca") == e.row.get("sca")
        ),
        None,
    )
    return None if row is None or "dominated_by_best" not in row else bool(row["dominated_by_best"])


def _best_within_limits(record: dict) -> bool | None:
    """The best design's sine_/step_ constraints (the physical limits) all hold."""
    best = record.get("best") or {}
    rows = [
        c for c in best.get("constraints") or [] if c["constraint"].startswith(("sine_", "step_"))
    ]
    if not rows:
        return None
    return bool(best.get("evaluation", {}).get("stable")) and all(c["satisfied"] for c in rows)
