"""The batched Sobol screen of a problem's box, with what it found (the quick global phase).

Measured on the main job (``benchmarks/bench_studies.py``): at the quick budget Optuna's TPE
trials find no feasible design of ``max-bandwidth-extended`` (0 of 384) and cost most of the
run, while IPOPT started from the best points of a 4096-point screen reaches the optimum from
every start. So ``optuna+ipopt`` at the quick budget of a nominal problem screens and polishes
(:class:`~swashlab.design.optimise.combined.SearchThenPolish`), and this module keeps the
screen's record: how many designs it evaluated, how many were feasible, its best, its cost.
:func:`swashlab.design.optimise.search.screen` (IPOPT's starts) takes the best points of this
screen (least total violation, then best first objective).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swashlab.design.forking import fork_map
from swashlab.design.optimise.base import FEASIBILITY_RTOL, Problem, constraint_matrix

__all__ = ["SCREEN_SAMPLES", "Screen", "sobol_screen"]

SCREEN_SAMPLES = 4096
"""Sobol points of the screen: a power of two (balanced Sobol sets)."""


@dataclass(frozen=True)
class Screen:
    """Every screened design, its total constraint violation and first objective (signed so
    that larger is better), and the screen's wall time [s]."""

    values: np.ndarray
    violation: np.ndarray
    objective: np.ndarray
    seconds: float
    feasible: np.ndarray

    @property
    def order(self) -> np.ndarray:
        """Least violated first, then best in the first objective."""
        return np.lexsort((-self.objective, self.violation))

    def best(self, count: int) -> list[list[float]]:
        """The first ``count`` designs in :attr:`order`."""
        return [list(self.values[i]) for i in self.order[: max(count, 0)]]

    def record(self, sign: float = 1.0) -> dict:
        """The lab-record entry: samples, feasible count, best feasible objective, seconds."""
        ok = self.feasible & np.isfinite(self.objective)
        best = float(sign * self.objective[ok].max()) if ok.any() else None
        return {
            "method": "sobol screen",
            "samples": int(self.values.shape[0]),
            "feasible": int(self.feasible.sum()),
            "best_feasible": best,
            "seconds": self.seconds,
            "seconds_per_design": self.seconds / max(self.values.shape[0], 1),
        }


def _evaluate_halves(problem: Problem, values: np.ndarray) -> dict[str, np.ndarray]:
    """``problem.evaluator.evaluate(values)``, the second half of the rows on the other core
    (:func:`~swashlab.design.forking.fork_map`): each row's metrics do not depend on the other
    rows of its batch, so the joined arrays equal one batch's (a test checks it)."""
    half = (values.shape[0] // 2) & ~63  # a multiple of 64 rows: the kernels' tiles stay aligned
    if half == 0:
        return problem.evaluator.evaluate(values)
    parts = fork_map(problem.evaluator.evaluate, [values[:half], values[half:]])
    rows = zip(parts, [half, values.shape[0] - half], strict=True)
    if any(np.ndim(v) == 0 or len(v) != n for part, n in rows for v in part.values()):
        return problem.evaluator.evaluate(values)  # not one value per row: not split
    return {key: np.concatenate([parts[0][key], parts[1][key]]) for key in parts[0]}


def sobol_screen(problem: Problem, seed: int, *, samples: int = SCREEN_SAMPLES) -> Screen:
    """Evaluate ``samples`` scrambled Sobol points of the box in one batch (uniform in log for
    the log variables)."""
    from scipy.stats import qmc

    started = time.perf_counter()
    low, high = problem.bounds
    logs = np.array([v.log for v in problem.variables])
    u = qmc.Sobol(len(low), scramble=True, seed=seed).random(samples)
    safe_low, safe_high = np.where(logs, low, 1.0), np.where(logs, high, 1.0)
    log_values = np.exp(np.log(safe_low) + u * (np.log(safe_high) - np.log(safe_low)))
    values = np.where(logs, log_values, low + u * (high - low))
    out = _evaluate_halves(problem, values)
    matrix = constraint_matrix(out, problem.constraints)
    violation = np.clip(matrix, 0.0, None).sum(axis=1)
    sign = 1.0 if problem.objectives[0].direction == "maximize" else -1.0
    objective = np.nan_to_num(sign * out[problem.objectives[0].key], nan=-np.inf)
    feasible = (matrix <= FEASIBILITY_RTOL).all(axis=1) & np.asarray(out["stable"], bool)
    seconds = time.perf_counter() - started
    return Screen(values, violation, objective, seconds, feasible)
