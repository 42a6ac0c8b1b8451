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

The usage limits (pump share, valve opening, stroke for a 1 cm pilot sine) are read, by default
(``usage_at="guaranteed"``), at the *guaranteed* bandwidth t: every plant must follow the sine
the design promises everywhere. ``usage_at="each_sample"`` reads them at each sample's own
bandwidth instead, which also demands a light rotor follow 1 cm at its own, faster crossing.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Sequence
from typing import Literal

import numpy as np
from scipy.optimize import brentq

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.optimise import base
from swashlab.design.optimise.base import ConstraintSpec, ObjectiveSpec
from swashlab.design.optimise.ipopt import IPOPT_SOLVED, BandwidthProblem, solve_multi_model
from swashlab.design.progress import SILENT, Progress, iteration_listener
from swashlab.models import PlantParameters

__all__ = [
    "RobustEvaluator",
    "RobustExchange",
    "UsageAt",
    "exchange_ipopt",
    "sample_set",
    "usable_bandwidth",
    "worst_case",
]

UsageAt = Literal["guaranteed", "each_sample"]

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
        from scipy.stats import qmc  # here: scipy.stats costs ~1 s to import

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
        usage_at: UsageAt = "guaranteed",
    ) -> None:
        self.evaluator = evaluator
        self.usage_at = usage_at
        self.n_design = n_design
        self.samples = sample_values
        self.larger_is_worse: dict[str, bool] = {}
        for o in objectives:
            self.larger_is_worse[o.key] = o.direction == "minimize"
        for c in constraints:
            self.larger_is_worse[c.key] = c.max is not None

    @property
    def needs(self) -> tuple[str, ...]:
        """The keys :meth:`evaluate` reads: stability and every objective and constraint."""
        return ("stable", "max_real_pole", *self.larger_is_worse)

    def per_sample(
        self, values: np.ndarray, keys: Sequence[str] | None = None
    ) -> dict[str, np.ndarray]:
        """Every metric (or those of ``keys``) of every (design, sample) pair, shaped (N, S).

        All the pairs are one batch of the evaluator (the fast engine's compiled matrices and
        one eigen-decomposition per pair)."""
        values = np.atleast_2d(values)
        n, s = values.shape[0], self.samples.shape[0]
        rows = np.concatenate([np.repeat(values, s, axis=0), np.tile(self.samples, (n, 1))], axis=1)
        if self.usage_at == "each_sample":
            out = self.evaluator.evaluate(rows, keys=keys)
            return {k: v.reshape(n, s) for k, v in out.items()}
        rotor = f"{self.evaluator.rotor_output}.bandwidth_hz"

        def guaranteed(metrics: dict[str, np.ndarray]) -> np.ndarray:
            bandwidth = np.where(metrics["stable"], metrics[rotor], np.nan).reshape(n, s)
            with warnings.catch_warnings():  # a design unstable on every sample: nan is right
                warnings.simplefilter("ignore", RuntimeWarning)
                return np.repeat(np.nanmin(bandwidth, axis=1), s)

        # one chunk, so that every design's samples are in it together
        out = self.evaluator.evaluate(
            rows, usage_frequency_hz=guaranteed, chunk=rows.shape[0], keys=keys
        )
        return {k: v.reshape(n, s) for k, v in out.items()}

    def evaluate(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The worst case over the samples of every objective and constraint key, per design."""
        full = self.per_sample(values, self.needs)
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


def usable_bandwidth(
    robust: RobustEvaluator,
    design: Sequence[float],
    sample: int,
    constraints: Sequence[ConstraintSpec],
    *,
    tolerance: float = 1e-6,
    grid: int = 400,
) -> float:
    """The 1 cm (large-signal) bandwidth [Hz] of ``design`` on one sample.

    The largest f up to the sample's −3 dB bandwidth such that the pilot sine at every
    frequency up to f stays within the usage limits (pump share, valve opening, stroke): the
    bandwidth itself when the limits hold there, as the nominal problem requires, and less when
    a design promised only a lower (guaranteed) frequency. nan when the sample is unstable.
    """
    usage = [c for c in constraints if c.key.startswith("sine.")]
    row = np.r_[np.asarray(design, float), robust.samples[sample]][None, :]
    evaluator = robust.evaluator
    out = evaluator.evaluate(row, usage=False, margins=False)
    bandwidth = float(out[f"{evaluator.rotor_output}.bandwidth_hz"][0])
    if not (out["stable"][0] and math.isfinite(bandwidth)) or not usage:
        return bandwidth if out["stable"][0] else math.nan

    def excess(f_hz: np.ndarray) -> np.ndarray:
        values = evaluator.usage(np.repeat(row, f_hz.size, axis=0), f_hz)
        return np.max([c.violation(values[c.key]) for c in usage], axis=0) - tolerance

    f = np.geomspace(bandwidth * 1e-3, bandwidth, grid)
    bad = excess(f) > 0
    if not bad.any():
        return bandwidth
    first = int(np.argmax(bad))
    if first == 0:
        return 0.0
    return float(
        brentq(lambda x: excess(np.array([x]))[0], f[first - 1], f[first], xtol=1e-12, rtol=1e-12)
    )


def exchange_ipopt(
    problem: BandwidthProblem,
    robust: RobustEvaluator,
    names: Sequence[str],
    start: Sequence[float],
    constraints: Sequence[ConstraintSpec],
    objective_key: str,
    *,
    max_iter: int = 200,
    progress: Progress = SILENT,
) -> dict:
    """Multi-model IPOPT on a growing active set of samples until the full set holds.

    ``progress`` hears each round (its active samples), each IPOPT iteration's worst crossing,
    and each round's check on the full set: its worst sample and the constraints violated."""

    def plant(i: int) -> PlantParameters:
        return problem.params.replace(**dict(zip(names, robust.samples[i], strict=True)))

    design = np.asarray(start, float)
    needs = (*robust.needs, objective_key, *(c.key for c in constraints))
    full = robust.per_sample(design[None, :], needs)
    bandwidth = full[objective_key][0]
    order = np.argsort(np.nan_to_num(bandwidth, nan=-np.inf))
    active = sorted({0, *order[: ACTIVE_START - 1].tolist()})
    rounds = []
    total = robust.samples.shape[0]
    progress.phase("robust exchange")
    for number in range(1, EXCHANGE_ROUNDS + 1):
        guesses = np.nan_to_num(bandwidth[active], nan=1.0)
        progress.note(
            f"exchange round {number} of at most {EXCHANGE_ROUNDS}: IPOPT on {len(active)} of"
            f" {total} samples"
        )
        iteration = iteration_listener(
            progress, number - 1, "worst", round=f"{number} of at most {EXCHANGE_ROUNDS}"
        )
        result = solve_multi_model(
            problem,
            [plant(i) for i in active],
            design,
            guesses,
            max_iter=max_iter,
            usage_at=robust.usage_at,
            on_iteration=iteration,
            progress=progress,
        )
        candidate = np.array(result.design)
        full = robust.per_sample(candidate[None, :], needs)
        stable = full["stable"][0]
        violation = np.where(stable, 0.0, 1e3)
        violated: dict[str, int] = {} if stable.all() else {"stable": int((~stable).sum())}
        for c in constraints:
            v = c.violation(full[c.key][0])
            violation = np.maximum(violation, np.where(stable, v, 1e3))
            broken = int((stable & (v > 1e-6)).sum())
            if broken:
                violated[c.key] = broken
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
        finite = np.where(stable & np.isfinite(bandwidth), bandwidth, np.inf)
        worst_at = int(np.argmin(finite)) if np.isfinite(finite).any() else -1
        listed = ", ".join(f"{key} on {n}" for key, n in violated.items()) or "none"
        progress.note(
            f"exchange round {number}: {result.status}, {result.iterations} iterations,"
            f" {result.seconds:.1f} s; on all {total} samples worst {worst:.4g} Hz at sample"
            f" {worst_at}; violated: {listed}"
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
            rounds and rounds[-1]["violated_samples"] == 0 and rounds[-1]["status"] in IPOPT_SOLVED
        ),
    }


class RobustExchange(base.Optimiser):
    """The robust polish: :func:`exchange_ipopt` from the problem's first start, kept when it
    raises the worst case of the first objective over the samples (else the start is kept).

    The problem's evaluator is a :class:`RobustEvaluator` over plants varying
    ``problem.sample_names``; ``problem.smooth`` is the nominal smooth form.
    """

    def solve(self, run: base.Run) -> base.OptimiserResult:
        problem = run.problem
        robust = problem.evaluator
        if problem.smooth is None or not isinstance(robust, RobustEvaluator):
            raise ValueError("the robust exchange needs a robust problem with its smooth form")
        started = time.perf_counter()
        key = problem.objectives[0].key
        start = list(problem.starts[0])
        exchange = exchange_ipopt(
            problem.smooth,
            robust,
            problem.sample_names,
            start,
            problem.constraints,
            key,
            max_iter=run.budget.max_iter,
            progress=run.progress,
        )
        chosen = start
        polished = exchange["design"]
        if worst_case(robust, polished, key)["value"] > worst_case(robust, start, key)["value"]:
            chosen = polished
        rounds = exchange["rounds"]
        last = rounds[-1] if rounds else {"status": "not run", "violated_samples": -1}
        if exchange["success"]:
            outcome = base.Outcome.CONVERGED
        elif len(rounds) == EXCHANGE_ROUNDS:
            outcome = base.Outcome.BUDGET_EXHAUSTED
        else:
            outcome = base.Outcome.FAILED
        design = tuple(float(x) for x in chosen)
        return base.OptimiserResult(
            candidates=(base.Candidates("robust exchange", (design,)),),
            best=base.best_feasible(problem, [design]),
            outcome=outcome,
            solver_status=(
                f"{last['status']} after {len(rounds)} rounds, {last['violated_samples']} of "
                f"{robust.samples.shape[0]} samples violated"
            ),
            resumed=False,
            seconds=time.perf_counter() - started,
            record={"ipopt_exchange": exchange},
        )
