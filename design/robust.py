"""Robust (multi-model) design: the worst case over a set of plant samples.

As MATLAB's ``systune`` over plant arrays: the objective is the worst case over the samples
(the nominal plant, the vertices of the parameter box and a Sobol set) and every constraint must
hold for every sample. Two back-ends share the sample set:

- Optuna sees, for each trial, the worst value of every metric over the samples (the minimum
  bandwidth, the maximum peak, the minimum phase margin, ...), all samples of all trials of a
  batch evaluated in one batched call;
- IPOPT solves the epigraph form (max t s.t. bandwidth_s ≥ t and every constraint for every
  sample s) on an *active set* of samples, which an exchange loop grows with the samples the
  full set shows violated or worst, until the design holds on all of them.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy.stats import qmc

from swashlab.models import PlantParameters

from .batch import BatchEvaluator
from .optimize_ipopt import BandwidthProblem, solve_multi_model
from .optimize_optuna import ConstraintSpec, ObjectiveSpec

__all__ = ["RobustEvaluator", "exchange_ipopt", "sample_set", "worst_case"]

EXCHANGE_ROUNDS = 8
ACTIVE_START = 4  # nominal + the worst few samples of the start design


def sample_set(
    params: PlantParameters,
    box: dict[str, tuple[float, float]],
    *,
    vertices: bool,
    samples: int,
    seed: int,
) -> tuple[list[str], np.ndarray]:
    """(names, values): row 0 the nominal plant, then the box's vertices, then Sobol points."""
    names = list(box)
    rows = [[getattr(params, n) for n in names]]
    lo = np.array([box[n][0] for n in names])
    hi = np.array([box[n][1] for n in names])
    if vertices:
        rows += [list(corner) for corner in itertools.product(*zip(lo, hi, strict=True))]
    if samples:
        count = 2 ** math.ceil(math.log2(samples))
        points = qmc.Sobol(len(names), scramble=True, seed=seed).random(count)[:samples]
        rows += list(lo + points * (hi - lo))
    return names, np.array(rows, dtype=float)


class RobustEvaluator:
    """A :class:`BatchEvaluator`-like object returning each metric's worst case over samples."""

    def __init__(
        self,
        evaluator: BatchEvaluator,
        n_design: int,
        sample_values: np.ndarray,
        objectives: Sequence[ObjectiveSpec],
        constraints: Sequence[ConstraintSpec],
    ) -> None:
        self.evaluator = evaluator
        self.n_design = n_design
        self.samples = sample_values
        self.larger_is_worse: dict[str, bool] = {}
        for o in objectives:
            self.larger_is_worse[o.key] = o.direction == "minimize"
        for c in constraints:
            self.larger_is_worse[c.key] = c.max is not None

    def per_sample(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """Every metric of every (design, sample) pair, shaped (N, S)."""
        values = np.atleast_2d(values)
        n, s = values.shape[0], self.samples.shape[0]
        rows = np.concatenate([np.repeat(values, s, axis=0), np.tile(self.samples, (n, 1))], axis=1)
        out = self.evaluator.evaluate(rows)
        return {k: v.reshape(n, s) for k, v in out.items()}

    def evaluate(self, values: np.ndarray) -> dict[str, np.ndarray]:
        full = self.per_sample(values)
        out = {
            "stable": full["stable"].all(axis=1),
            "max_real_pole": full["max_real_pole"].max(axis=1),
        }
        for key, worse_up in self.larger_is_worse.items():
            data = np.where(full["stable"], full[key], np.nan)
            with warnings.catch_warnings():  # a design unstable on every sample: nan is right
                warnings.simplefilter("ignore", RuntimeWarning)
                out[key] = np.nanmax(data, axis=1) if worse_up else np.nanmin(data, axis=1)
        return out


def worst_case(robust: RobustEvaluator, design: Sequence[float], key: str) -> dict:
    """Worst value of ``key`` over the samples for one design, and which sample it is."""
    full = robust.per_sample(np.asarray(design, float)[None, :])
    values = np.where(full["stable"][0], full[key][0], np.nan)
    worse_up = robust.larger_is_worse.get(key, False)
    index = int(np.nanargmax(values) if worse_up else np.nanargmin(values))
    return {
        "value": float(values[index]),
        "sample": index,
        "all_stable": bool(full["stable"][0].all()),
        "nominal": float(values[0]),
    }


def exchange_ipopt(
    problem: BandwidthProblem,
    robust: RobustEvaluator,
    names: Sequence[str],
    start: Sequence[float],
    constraints: Sequence[ConstraintSpec],
    objective_key: str,
    *,
    max_iter: int = 200,
) -> dict:
    """Multi-model IPOPT on a growing active set of samples until the full set holds."""

    def plant(i: int) -> PlantParameters:
        return problem.params.replace(**dict(zip(names, robust.samples[i], strict=True)))

    design = np.asarray(start, float)
    full = robust.per_sample(design[None, :])
    bandwidth = full[objective_key][0]
    order = np.argsort(np.nan_to_num(bandwidth, nan=-np.inf))
    active = sorted({0, *order[: ACTIVE_START - 1].tolist()})
    rounds = []
    for _ in range(EXCHANGE_ROUNDS):
        guesses = np.nan_to_num(bandwidth[active], nan=1.0)
        result = solve_multi_model(
            problem, [plant(i) for i in active], design, guesses, max_iter=max_iter
        )
        candidate = np.array(result.design)
        full = robust.per_sample(candidate[None, :])
        stable = full["stable"][0]
        violation = np.where(stable, 0.0, 1e3)
        for c in constraints:
            v = c.violation(full[c.key][0])
            violation = np.maximum(violation, np.where(stable, v, 1e3))
        bandwidth = full[objective_key][0]
        worst = float(np.nanmin(np.where(stable, bandwidth, np.nan))) if stable.any() else math.nan
        rounds.append(
            {
                "active": [int(i) for i in active],
                "status": result.status,
                "iterations": result.iterations,
                "seconds": result.seconds,
                "ipopt_worst_bandwidth_hz": result.worst_bandwidth_hz,
                "checked_worst_bandwidth_hz": worst,
                "violated_samples": int((violation > 1e-6).sum()),
            }
        )
        design = candidate
        new = [int(i) for i in np.argsort(-violation) if violation[i] > 1e-6 and i not in active]
        low = [
            int(i)
            for i in np.argsort(np.nan_to_num(bandwidth, nan=-np.inf))
            if i not in active and bandwidth[i] < result.worst_bandwidth_hz * (1 - 1e-4)
        ]
        additions = (new + low)[:3]
        if not additions:
            break
        active = sorted({*active, *additions})
    return {
        "design": design.tolist(),
        "rounds": rounds,
        "success": bool(
            rounds
            and rounds[-1]["violated_samples"] == 0
            and rounds[-1]["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        ),
    }
