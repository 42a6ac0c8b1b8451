"""The report's verification section: the subject's best design on the nonlinear rig.

The optimisers guard the hardware with a linear proxy; this section replays the best design on
the rig of three FCAs sharing one pump (:mod:`swashlab.design.verify.nonlinear`, its quick
mode: the large-signal response at the study's pilot amplitude near the bandwidth, the
collective and cyclic sine at the bandwidth, the step and the load test) and prints one
verdict per check with the linear model's figure beside the nonlinear one. ``swashlab verify``
gives the full set (three amplitudes, the wider sweep).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from swashlab.design.forking import Pending, start
from swashlab.design.report.document import Doc
from swashlab.design.report.reading import fmt, record_name
from swashlab.design.study.run import design_from_dict
from swashlab.design.verify import Verification, verify_design
from swashlab.design.verify.plots import plot_verification
from swashlab.models.errors import SwashlabError
from swashlab.models.rig import RigParameters

__all__ = ["FIGURE", "start_verification", "verification_section"]

FIGURE = "verification.png"

_CACHE: dict[str, Verification] = {}
"""Verifications of this process by design (a report written twice verifies once)."""


def _verified(design_data: dict, amplitude_m: float) -> Verification:
    key = json.dumps([design_data, amplitude_m], sort_keys=True)
    if key not in _CACHE:
        _CACHE[key] = verify_design(
            design_from_dict(design_data), amplitude_m=amplitude_m, quick=True
        )
    return _CACHE[key]


_ERRORS = (SwashlabError, ValueError, RuntimeError)
"""What a verification that cannot run raises (the section then says why)."""


def _subject(records: Sequence[dict]) -> tuple[dict, float] | None:
    """The first record's best design and the pilot amplitude [m] it is verified at."""
    best = records[0].get("best") or {}
    design_data = best.get("design")
    if not design_data:
        return None
    usage = (best.get("evaluation") or {}).get("sine_usage") or {}
    return design_data, float(usage.get("amplitude_m") or 0.01)


def _verify_and_plot(design_data: dict, amplitude_m: float, figure: Path | None) -> tuple:
    """("ok", verification, figure drawn) or ("error", exception): what a forked child sends."""
    try:
        v = _verified(design_data, amplitude_m)
    except _ERRORS as exc:
        return ("error", exc)
    drawn = figure is not None and bool(v.responses)
    if drawn:
        plot_verification(v, design_from_dict(design_data), RigParameters.thesis(), figure)
    return ("ok", v, drawn)


def start_verification(records: Sequence[dict], folder: Path | None = None) -> Pending | None:
    """Start the verification of the first record's best design (and its figure in
    ``folder``) in a forked child (:mod:`swashlab.design.forking`), so that the rest of the
    report is drawn meanwhile; give the result to :func:`verification_section`. None: no
    design to verify."""
    subject = _subject(records)
    if subject is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # both processes draw: imported once, before the fork

    return start(_verify_and_plot, *subject, None if folder is None else folder / FIGURE)


def _difference(name: str, nonlinear: float | None, linear: float | None) -> str:
    if nonlinear is None or linear is None or not all(map(math.isfinite, (nonlinear, linear))):
        return "–"
    if name.endswith("_db"):
        return f"{nonlinear - linear:+.2f} dB"
    if linear == 0:
        return "–"
    return f"{nonlinear / linear - 1:+.1%}"


def verification_section(
    doc: Doc, records: Sequence[dict], folder: Path | None = None, pending: Pending | None = None
) -> dict | None:
    """Write the section for the first record's best design; its summary (None: no design).

    With ``folder``, the figure ``verification.png`` (large-signal gains beside the
    small-signal Bode magnitude; the collective sine's supply pressure) is written there.
    ``pending``: what :func:`start_verification` started for the same records and folder."""
    record = records[0]
    doc.h(2, "Nonlinear verification")
    subject = _subject(records)
    if subject is None:
        doc.p("No best design to verify.")
        return None
    design_data, amplitude = subject
    figure = None if folder is None else folder / FIGURE
    outcome = None
    if pending is not None:
        try:
            outcome = pending.result()
        except Exception:  # the child failed outside the verification: do it here
            outcome = None
    if outcome is None:
        outcome = _verify_and_plot(design_data, amplitude, figure)
    if outcome[0] == "error":
        exc = outcome[1]
        doc.p(f"The verification could not run: {exc}")
        return {"design": record_name(record), "error": str(exc)}
    v, drawn = outcome[1], outcome[2]
    _CACHE.setdefault(json.dumps([design_data, amplitude], sort_keys=True), v)
    doc.p(
        f"The best design of {record_name(record)} on the nonlinear rig: three FCAs at 120° "
        "(table 1.3) with the nonlinear hydraulics (orifice flows, 1 mm spool limit, end stops, "
        "chamber pressures floored at cavitation) sharing one pump (table 3.5: 59.2 L/min, "
        "21.2 → 20.1 MPa regulation line) through a 0.5 L supply line. Each number is the "
        "fundamental over whole cycles after the transient; `swashlab verify` gives the full "
        "set (three pilot amplitudes, a wider sweep)."
    )
    rows = []
    for check in v.checks:
        mark = "pass" if check.passed else ("**FAIL**" if check.ok else "**run failed**")
        rows.append([check.name, mark, check.verdict])
    doc.table(["check", "verdict", "numbers"], rows)
    diffs = []
    for check in v.checks:
        for name, linear in check.linear.items():
            nonlinear = check.numbers.get(name)
            diffs.append(
                [
                    check.name,
                    name,
                    fmt(linear, ".4g"),
                    fmt(nonlinear, ".4g"),
                    _difference(name, nonlinear, linear),
                ]
            )
    if diffs:
        doc.table(["check", "metric", "linear", "nonlinear", "difference"], diffs)
    if drawn:
        doc.image(
            FIGURE,
            "Left: the rotor output's gain on the rig (markers, the fundamental of each sine "
            f"test at ±{amplitude * 1e3:g} mm) beside the linear model's |G|/|G(0)|; dotted: "
            "−3 dB and the linear bandwidth. Right: the collective sine (all three FCAs) at the "
            "bandwidth: supply pressure against the pump's regulation end, flow demand against "
            "the pump's 59.2 L/min.",
        )
    summary = {"design": record_name(record), **v.to_dict()}
    summary.pop("seconds")  # a report's summary holds numbers that repeat, not timings
    return summary
