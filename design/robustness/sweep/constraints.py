"""A sweep's constraints checked on arrays of samples (``StudyContext.check`` vectorised)."""

from __future__ import annotations

import types
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.robustness.sweep.schema import PLANT
from swashlab.design.study.schema import HARDWARE_LIMITS, Constraint

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = ["constraint_limits", "constraint_rows", "meets_constraints", "within_bounds"]


def constraint_limits(sweep: Sweep, values: np.ndarray) -> list[tuple[Constraint, Any, Any]]:
    """Each constraint with its bounds; hardware limits per sample when their inputs vary."""
    params: dict[str, Any] = dict(sweep.design.params.as_dict())
    for j, name in enumerate(sweep.variables):
        if name in PLANT:
            params[name] = values[:, j]
    ns = types.SimpleNamespace(**params)
    out = []
    for c in sweep.constraints:
        high = c.max
        if isinstance(high, str):
            high = HARDWARE_LIMITS[high][1](ns)  # type: ignore[arg-type]
        out.append((c, c.min, high))
    return out


def within_bounds(value: np.ndarray, low, high) -> np.ndarray:
    """The study's bound check on arrays (nan fails; bounds widened by CONSTRAINT_RTOL)."""
    from swashlab.design.study.run import CONSTRAINT_RTOL

    ok = ~np.isnan(value)
    with np.errstate(invalid="ignore"):
        if low is not None:
            ok &= value >= low - CONSTRAINT_RTOL * np.maximum(np.abs(low), 1e-12)
        if high is not None:
            ok &= value <= high + CONSTRAINT_RTOL * np.maximum(np.abs(high), 1e-12)
    return ok


def meets_constraints(
    sweep: Sweep, out: Mapping[str, np.ndarray], values: np.ndarray
) -> tuple[np.ndarray, list[np.ndarray]]:
    """(meets every constraint, per-constraint satisfied) — ``StudyContext.check`` on arrays."""
    stable = np.asarray(out["stable"], dtype=bool)
    ok = stable.copy()
    each = []
    for c, low, high in constraint_limits(sweep, values):
        if c.metric == "stable":
            sat = stable
        else:
            key = REGISTRY.batch_key(c.metric, c.output)
            sat = within_bounds(np.asarray(out[key], float), low, high)
        ok &= sat
        each.append(sat)
    return ok, each


def constraint_rows(sweep, out, values, i, each) -> list[dict[str, Any]]:
    """Sample ``i``'s value, bounds and verdict for every constraint (the nominal's table)."""
    rows = []
    for (c, low, high), sat in zip(constraint_limits(sweep, values[i : i + 1]), each, strict=True):
        value = (
            float(out["stable"][i])
            if c.metric == "stable"
            else float(out[REGISTRY.batch_key(c.metric, c.output)][i])
        )
        hi = None if high is None else float(np.ravel(high)[0])
        rows.append(
            {
                "constraint": c.label,
                "value": value,
                "min": low,
                "max": hi,
                "satisfied": bool(sat[i]),
            }
        )
    return rows
