"""The optimiser contract, for every registered back end (see ``design/optimise/base.py``).

One small seeded 2-mass problem (the rotor output's bandwidth over the layshaft ratio and the
SCA's proportional gain, under a 10 dB rotor peak, a 45° phase margin and the rig's hardware
limits) is given to each back end of ``OPTIMISERS`` with a tiny budget. Every back end must
return a best design that the exact one-at-a-time evaluation finds feasible, report a status,
give the same result twice for the same seed and, when it is resumable, give after an
interruption between two batches and a resume what the uninterrupted run gives.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from swashlab.design.analysis.evaluation import evaluate
from swashlab.design.optimise.base import Budget, Outcome, Store
from swashlab.design.optimise.registry import OPTIMISERS, optimiser
from swashlab.design.optimise.search import open_storage
from swashlab.design.study.run import StudyContext, study_problem
from swashlab.design.study.schema import Study, resolve_limit

SEED = 7
START = (0.03, 0.2)  # K_ls, K_P: a feasible design, where ``none`` evaluates
BUDGET = Budget(trials=128, batch_size=64, starts=2, max_iter=100)
LIMITS = {"Q_L": "pump_share", "x_v": "valve_max_opening", "x_p": "piston_half_stroke"}
M3_PER_S_TO_L_PER_MIN = 6e4
RTOL = 1e-6


class Interrupted(Exception):
    """Raised from the progress callback: the run stops between two batches."""


def _study(method: str) -> Study:
    return Study.from_dict(
        {
            "study": {"name": "contract", "seed": SEED},
            "model": {"kind": "2mass"},
            "structure": {"sca": "P"},
            "variables": [
                {"name": "K_ls", "low": 0.02, "high": 0.5, "log": True, "start": START[0]},
                {"name": "K_P", "low": 0.0, "high": 3.0, "start": START[1]},
            ],
            "objectives": [{"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}],
            "constraints": [
                {"metric": "peak_db", "output": "x_R", "max": 10.0},
                {"metric": "stable"},
                {"metric": "phase_margin_deg", "min": 45.0},
                {"metric": "sine_flow_l_per_min", "max": "pump_share"},
                {"metric": "sine_spool_opening_m", "max": "valve_max_opening"},
                {"metric": "sine_piston_travel_m", "max": "piston_half_stroke"},
            ],
            "optimizer": {"method": method},
        }
    )


def _run(name: str, store_dir: Path | None, *, interrupt_after: int | None = None):
    ctx = StudyContext(_study(name))
    entry = OPTIMISERS[name]
    problem = study_problem(ctx, smooth=entry.gradient).with_starts([START])
    store = None
    if entry.resumable:
        store = Store(open_storage("", store_dir), "contract", {"problem": "contract"}, "journal")

    def progress(done, total, _):
        if interrupt_after is not None and done >= interrupt_after:
            raise Interrupted

    result = optimiser(name).run(problem, BUDGET, seed=SEED, store=store, progress=progress)
    return ctx, result


_RUNS: dict[str, tuple] = {}


@pytest.fixture(params=list(OPTIMISERS))
def run(request, tmp_path_factory):
    """The first run of each back end, shared by the tests that only read it."""
    name = request.param
    if name not in _RUNS:
        _RUNS[name] = _run(name, tmp_path_factory.mktemp(name.replace("+", "_")))
    return name, *_RUNS[name]


def test_best_design_is_feasible_in_the_exact_evaluation(run):
    name, ctx, result = run
    assert result.best is not None, (name, result.solver_status)
    assert result.best in {d for c in result.candidates for d in c.designs}
    for value, v in zip(result.best, ctx.study.variables, strict=True):
        assert v.low <= value <= v.high
    ev = evaluate(ctx.design(result.best))  # independent of the batched check
    assert ev.stable
    rotor = ev.channels["x_R"]
    assert rotor.peak_db <= 10.0 * (1 + RTOL)
    assert ev.margins.phase_margin_deg >= 45.0 * (1 - RTOL)
    for signal, limit in LIMITS.items():
        value = ev.sine_usage.peaks[signal] * (M3_PER_S_TO_L_PER_MIN if signal == "Q_L" else 1)
        assert value <= resolve_limit(limit, ctx.params) * (1 + RTOL), (name, signal)
    if OPTIMISERS[name].searches:  # a search improves on the feasible start
        start = evaluate(ctx.design(START)).channels["x_R"].bandwidth_hz
        assert rotor.bandwidth_hz > start


def test_status_is_reported(run):
    name, _, result = run
    assert isinstance(result.outcome, Outcome)
    assert isinstance(result.solver_status, str) and result.solver_status
    assert math.isfinite(result.seconds) and result.seconds >= 0.0
    assert not result.resumed
    if OPTIMISERS[name].searches:
        assert result.outcome in (Outcome.CONVERGED, Outcome.BUDGET_EXHAUSTED), result
        assert result.record  # what the lab record shows of the run
    else:
        assert result.outcome == Outcome.EVALUATED


def test_same_seed_gives_the_same_result(run, tmp_path):
    name, _, first = run
    _, second = _run(name, tmp_path)
    assert second.candidates == first.candidates
    assert second.best == first.best


@pytest.mark.parametrize("name", [n for n, e in OPTIMISERS.items() if e.resumable])
def test_interrupted_and_resumed_gives_the_uninterrupted_result(name, tmp_path):
    if name not in _RUNS:
        _RUNS[name] = _run(name, tmp_path / "uninterrupted")
    _, uninterrupted = _RUNS[name]
    with pytest.raises(Interrupted):
        _run(name, tmp_path / "resumed", interrupt_after=BUDGET.batch_size)
    _, resumed = _run(name, tmp_path / "resumed")
    assert resumed.resumed
    assert resumed.candidates == uninterrupted.candidates
    assert resumed.best == uninterrupted.best
