"""Points of the unit cube for each sampler, and their scaling onto the swept ranges."""

from __future__ import annotations

import warnings
from collections.abc import Iterator

import numpy as np

from swashlab.design.robustness.sweep.schema import SAMPLERS
from swashlab.design.study.validation import unknown_choice
from swashlab.models.errors import BadInput

__all__ = ["sample_unit", "scale_unit"]


def _qmc(kind: str, d: int, seed: int):
    from scipy.stats import qmc

    cls = qmc.Sobol if kind == "sobol" else qmc.LatinHypercube
    try:
        return cls(d, scramble=True, rng=seed)
    except TypeError:  # scipy < 1.15
        return cls(d, scramble=True, seed=seed)


def sample_unit(
    sampler: str, d: int, n: int, *, seed: int = 0, grid_points: int = 5, chunk: int = 4096
) -> Iterator[np.ndarray]:
    """Points of the unit cube [0, 1]^d, ``n`` in all, in chunks of at most ``chunk`` rows.

    ``grid``: the full factorial of ``grid_points`` levels per axis (n = grid_points^d);
    ``vertices``: the 2^d corners; ``sobol``/``lhs``: scrambled :mod:`scipy.stats.qmc`
    sequences (LHS is drawn whole, it stratifies over all n); ``montecarlo``:
    ``numpy.random.default_rng(seed)``.
    """
    if sampler not in SAMPLERS:
        raise BadInput(f"sampler: {unknown_choice(sampler, SAMPLERS)}")
    if sampler == "sobol":
        engine = _qmc("sobol", d, seed)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*balance properties.*")
            for start in range(0, n, chunk):
                yield engine.random(min(chunk, n - start))
    elif sampler == "lhs":
        points = _qmc("lhs", d, seed).random(n)
        for start in range(0, n, chunk):
            yield points[start : start + chunk]
    elif sampler == "montecarlo":
        rng = np.random.default_rng(seed)
        for start in range(0, n, chunk):
            yield rng.random((min(chunk, n - start), d))
    else:
        levels = grid_points if sampler == "grid" else 2
        for start in range(0, n, chunk):
            index = np.arange(start, min(n, start + chunk))
            digits = np.stack(np.unravel_index(index, (levels,) * d), axis=1)
            yield digits / (levels - 1.0)


def scale_unit(u: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Unit-cube points ``u`` (N × d) onto the box [low, high]; 1.0 lands exactly on high.

    The result is clipped into the box, so rounding never puts a sample past a range end.
    """
    values = np.where(u >= 1.0, high, low + u * (high - low))
    return np.clip(values, low, high)
