"""Load metrics of the closed loop: dynamic stiffness |F_ext/y|(j2πf) of a position output y.

Stiffness against the load is part of every flight-control actuator's specification: the
force amplitude [N] of the load actuator (``F_ext``, pilot at rest) that moves the output by a
unit amplitude [m]. With y = x_p it is the FCA's dynamic stiffness; with y = x_R (the rotor
output) it is the inverse of the rotor output's response to load |x_R/F_ext|.

The metrics are the minimum over :data:`LOAD_BAND_HZ` and the values at
:data:`LOAD_FREQUENCIES_HZ`. The minimum is found by one algorithm for every evaluator
(:func:`band_minimum`): a log grid of :data:`LOAD_POINTS` frequencies, then golden-section
search in log f between the grid neighbours of the smallest value, for one design
(:func:`load_metrics`, what :func:`~.evaluation.evaluate` records) and in the batched
evaluator alike. Tests check it against python-control's frequency response on a fine grid
and, for the 1-mass FCA, against Merritt's closed form of the hydraulic stiffness.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from swashlab.design.analysis.modal import ModalStack
from swashlab.models.linear import StateSpaceData

__all__ = [
    "LOAD_BAND_HZ",
    "LOAD_FREQUENCIES_HZ",
    "LOAD_KEYS",
    "LOAD_POINTS",
    "band_minimum",
    "load_metrics",
    "stiffness_function",
]

LOAD_BAND_HZ = (0.1, 20.0)
"""The band of the minimum [Hz]: the pilot's and the rotor's frequencies (thesis 3.1.4.2, 4.4)."""
LOAD_FREQUENCIES_HZ = (1.0, 10.0)
"""The named frequencies [Hz] of ``load_stiffness_n_per_m_at_<f>hz``."""
LOAD_POINTS = 400
"""Log-grid points of the band before the golden-section refinement."""
GOLDEN_ITERATIONS = 60
"""Golden-section steps: shrink the bracket (2 grid steps in log f) by 0.618^60 ≈ 3e-13."""
LOAD_KEYS = (
    "load_stiffness_min_n_per_m",
    *(f"load_stiffness_n_per_m_at_{f:g}hz" for f in LOAD_FREQUENCIES_HZ),
)
"""Per-output metric keys (``<output>.<key>`` in the batched evaluator's dict)."""

_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def band_minimum(
    stiffness: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    rows: int,
    band_hz: tuple[float, float] = LOAD_BAND_HZ,
    points: int = LOAD_POINTS,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(minimum, its frequency [Hz]) per row of ``stiffness`` over ``band_hz``.

    ``stiffness`` maps an (rows, m) array of frequencies [Hz] to the (rows, m) values.
    """
    low, high = band_hz
    grid = np.geomspace(low, high, points)
    values = stiffness(np.broadcast_to(grid, (rows, points)).copy())
    safe = np.where(np.isnan(values), np.inf, values)
    i = np.argmin(safe, axis=1)
    best = safe[np.arange(rows), i]
    f_best = grid[i]
    # bracket in log f: the grid neighbours of the smallest value (clipped to the band)
    a = np.log(grid[np.maximum(i - 1, 0)])
    b = np.log(grid[np.minimum(i + 1, points - 1)])
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc = stiffness(np.exp(c)[:, None])[:, 0]
    fd = stiffness(np.exp(d)[:, None])[:, 0]
    for _ in range(GOLDEN_ITERATIONS):
        left = fc < fd  # the minimum lies in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = b - _INV_PHI * (b - a)
        d_new = a + _INV_PHI * (b - a)
        probe = np.where(left, c_new, d_new)
        fp = stiffness(np.exp(probe)[:, None])[:, 0]
        fc, fd = np.where(left, fp, fd), np.where(left, fc, fp)
        c, d = np.where(left, c_new, d), np.where(left, c, d_new)
    refined = np.where(fc < fd, c, d)
    value = np.minimum(fc, fd)
    better = value < best
    best = np.where(better, value, best)
    f_best = np.where(better, np.exp(refined), f_best)
    bad = np.isnan(values).any(axis=1) | ~np.isfinite(best)
    return np.where(bad, np.nan, best), np.where(bad, np.nan, f_best)


def stiffness_function(
    ss: StateSpaceData, output: str
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """|F_ext/output|(j2πf) [N/m] of one design as a function of (1, m) frequencies [Hz].

    G(jω) from the one modal core (:class:`~.modal.ModalStack`, direct solves where it is
    ill-conditioned), decomposed once for every call (the grid and the refinement).
    """
    a, b, c, d = ss.channel(output, "F_ext")
    modal = ModalStack(np.asarray(a, float)[None])
    b1, c1 = np.asarray(b, float).reshape(1, -1), np.asarray(c, float).reshape(1, -1)
    d1 = np.asarray(d, float).reshape(1)
    r = modal.residues(b1, c1)

    def stiffness(f_hz: NDArray[np.float64]) -> NDArray[np.float64]:
        with np.errstate(divide="ignore"):
            return 1.0 / np.abs(modal.response(r, b1, c1, d1, 2 * np.pi * f_hz))

    return stiffness


def load_metrics(ss: StateSpaceData, output: str) -> dict[str, float]:
    """The load metrics of ``output`` [N/m] (and ``load_stiffness_min_hz`` [Hz]), one design.

    G(jω) from the one modal core (:class:`~.modal.ModalStack`, direct solves where it is
    ill-conditioned), decomposed once for the grid and the refinement.
    """
    stiffness = stiffness_function(ss, output)
    k_min, f_min = band_minimum(stiffness, 1)
    out = {"load_stiffness_min_n_per_m": float(k_min[0]), "load_stiffness_min_hz": float(f_min[0])}
    at = stiffness(np.array([LOAD_FREQUENCIES_HZ]))[0]
    for key, value in zip(LOAD_KEYS[1:], at, strict=True):
        out[key] = float(value)
    return out
