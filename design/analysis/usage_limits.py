"""Each usage figure beside the hardware limit it is checked against.

The sine and the 1 cm step are both linear-model responses to the pilot input; both are checked
against the same limits: the spool's peak opening against ``valve_max_opening``, the peak load
flow against one FCA's pump share, the piston's travel against ``piston_half_stroke``. A step
over a limit means the real valve saturates (or the pump runs short) on that step, so the
linear step response is not reached at that amplitude.
"""

from __future__ import annotations

import math

from swashlab.design.analysis.evaluation import Usage
from swashlab.design.analysis.registry import HARDWARE_LIMITS
from swashlab.models import PlantParameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = ["LIMIT_RTOL", "USAGE_LIMITS", "over_limits", "usage_checks"]

USAGE_LIMITS: dict[str, tuple[str, str, float]] = {
    "x_v": ("spool", "valve_max_opening", 1.0),
    "Q_L": ("flow", "pump_share", M3_PER_S_TO_L_PER_MIN),
    "x_p": ("piston", "piston_half_stroke", 1.0),
}
"""Usage signal -> (short name, :data:`HARDWARE_LIMITS` entry, factor from SI to its unit)."""

LIMIT_RTOL = 1e-6
"""A figure on its limit to this fraction is within it (IPOPT meets an active constraint to
its tolerance)."""


def usage_checks(usage: Usage, params: PlantParameters) -> dict[str, dict]:
    """Per limited signal: value and limit in the limit's unit, and ``within_limit``."""
    out: dict[str, dict] = {}
    for signal, (short, limit_name, factor) in USAGE_LIMITS.items():
        if signal not in usage.peaks:
            continue
        unit, limit_of = HARDWARE_LIMITS[limit_name]
        value = usage.peaks[signal] * factor
        limit = limit_of(params)
        out[signal] = {
            "figure": short,
            "value": value,
            "limit": limit,
            "unit": unit,
            "limit_name": limit_name,
            "within_limit": bool(math.isfinite(value) and value <= limit * (1 + LIMIT_RTOL)),
        }
    return out


def over_limits(usages: dict[str, Usage | None], params: PlantParameters) -> list[str]:
    """``"step 1 cm: spool"``-style names of every figure over its limit, in print order."""
    over = []
    for label, usage in usages.items():
        if usage is None:
            continue
        names = [c["figure"] for c in usage_checks(usage, params).values() if not c["within_limit"]]
        if names:
            over.append(f"{label}: {', '.join(names)}")
    return over
