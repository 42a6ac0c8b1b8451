"""Optimiser speed: IPOPT warm starts, Optuna trials/s on persistent storage, and the baseline.

The baseline is what a user would script by hand: ``scipy.optimize.minimize`` (SLSQP, finite-
difference gradients) over python-control metrics (``bandwidth``, ``frequency_response`` on a
400-point grid for the peak, ``stability_margins``, |G| for the usage limits), from the same
start as IPOPT on the same problem. Printed: seconds, objective reached, and the ratio.

    python benchmarks/bench_optimizers.py [--trials 1000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import control
import numpy as np
from scipy.optimize import minimize

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.optimise.ipopt import solve_bandwidth
from swashlab.design.optimise.search import (
    ConstraintSpec,
    ObjectiveSpec,
    VariableSpec,
    open_storage,
    run_optuna,
)
from swashlab.design.study.run import StudyContext, ipopt_problem, run_study
from swashlab.design.study.schema import Study, load_study
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def ipopt_warm_start(study_file: Path) -> tuple[float, float, float, np.ndarray]:
    """Run the study at its quick budget, then re-solve from its optimum perturbed by 5 %."""
    with tempfile.TemporaryDirectory() as tmp:
        data = load_study(study_file).to_dict()
        data["study"]["results"] = tmp
        study = Study.from_dict(data)
        record = run_study(study, quick=True)
    ctx = StudyContext(study)
    problem = ipopt_problem(ctx)
    optimum = np.array(list(record["best"]["variables"].values()))
    rng = np.random.default_rng(0)
    low, high = np.array(problem.low), np.array(problem.high)
    start = np.clip(optimum * (1 + 0.05 * rng.standard_normal(len(low))), low, high)
    warm = solve_bandwidth(problem, starts=[start], n_random=0, warm_start=True)
    s = warm.starts[0]
    if not s.success:
        print(f"  warm start did not succeed: {s.status} {s.reason}")
    return s.seconds, s.bandwidth_hz, warm.build_seconds, start


def baseline(study_file: Path, start: np.ndarray, target_hz: float) -> tuple[float, float, int]:
    """SLSQP + finite differences over python-control metrics, from ``start``."""
    ctx = StudyContext(load_study(study_file))
    problem = ipopt_problem(ctx)
    low, high = np.array(problem.low), np.array(problem.high)
    grid = 2 * np.pi * np.logspace(-1, 2, 400)
    calls = [0]

    def metrics(u):
        calls[0] += 1
        z = low + np.clip(u, 0, 1) * (high - low)
        design = ctx.design(z)
        ss = design.state_space()
        sys = ss.to_control()
        g = sys["x_R", "x_i"]
        if np.max(control.poles(g).real) >= 0:
            return None
        bw = control.bandwidth(-g) / (2 * np.pi)
        mag = np.abs(control.frequency_response(g, grid).magnitude).ravel() / 1.5
        peak = 20 * np.log10(mag.max())
        broken = design.state_space(break_at_valve=True).to_control()
        loop = -broken["x_v_cmd", "x_v_break"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pm = control.stability_margins(loop)[1]
        w = 2 * np.pi * bw
        flow = abs(sys["Q_L", "x_i"](1j * w)) * 0.01 * M3_PER_S_TO_L_PER_MIN
        return bw, peak, pm, flow

    def objective(u):
        m = metrics(u)
        return 0.0 if m is None else -m[0]

    def cons(u):
        m = metrics(u)
        if m is None:
            return np.array([-1.0, -1.0, -1.0])
        _, peak, pm, flow = m
        return np.array(
            [1.0 - peak, (pm - 45.0) / 45.0, (problem.sine_flow_max_l_per_min - flow) / 20.0]
        )

    u0 = (start - low) / (high - low)
    started = time.perf_counter()
    res = minimize(
        objective,
        u0,
        method="SLSQP",
        bounds=[(0, 1)] * len(u0),
        constraints=[{"type": "ineq", "fun": cons}],
        options={"maxiter": 60, "eps": 1e-6},
    )
    seconds = time.perf_counter() - started
    return seconds, -res.fun, calls[0]


def optuna_rate(trials: int) -> float:
    study = load_study(STUDIES / "max-bandwidth.toml")
    ctx = StudyContext(study)
    evaluator = BatchEvaluator("2mass", ctx.structure, ctx.params, ctx.controller, ctx.variables)
    variables = [VariableSpec(v.parameter, v.low, v.high, v.log) for v in study.variables]
    constraints = [
        ConstraintSpec("x_R.peak_db", max=1.0),
        ConstraintSpec("phase_margin_deg", min=45.0),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        storage = open_storage("", Path(tmp))
        started = time.perf_counter()
        run_optuna(
            evaluator,
            variables,
            [ObjectiveSpec("x_R.bandwidth_hz", "maximize")],
            constraints,
            storage=storage,
            study_name="bench",
            method="optuna-tpe",
            seed=0,
            trials=trials,
            batch_size=64,
        )
        return trials / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    args = parser.parse_args()
    for name in ("max-bandwidth.toml", "max-bandwidth-extended.toml"):
        seconds, bw, build, start = ipopt_warm_start(STUDIES / name)
        base_seconds, base_bw, calls = baseline(STUDIES / name, start, bw)
        print(
            f"{name}: IPOPT warm start {seconds:.2f} s -> {bw:.4f} Hz "
            f"(functions built once in {build:.2f} s)"
        )
        verdict = "reached" if base_bw >= 0.999 * bw else "did not reach"
        print(
            f"  scipy SLSQP + FD over python-control: {base_seconds:.1f} s, {calls} metric "
            f"evaluations -> {base_bw:.4f} Hz ({verdict} IPOPT's objective); "
            f"time ratio {base_seconds / seconds:.0f}x"
        )
    rate = optuna_rate(args.trials)
    print(
        f"Optuna TPE, 2-mass, journal-file storage, batches of 64: {rate:.0f} trials/s "
        f"over {args.trials} trials"
    )


if __name__ == "__main__":
    main()
