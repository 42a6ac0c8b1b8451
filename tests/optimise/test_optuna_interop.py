"""Optuna's own tools on a swashlab study (docs/optuna.md): named objectives, metrics with
units, unstable designs stored as infeasible without a finite stand-in, and the IPOPT-polished
optimum as a trial that plain Optuna's ``best_trial`` returns; optuna-dashboard's API lists it."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import optuna
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from swashlab.design.analysis.evaluation import evaluate
from swashlab.design.optimise.base import Budget, Store
from swashlab.design.optimise.registry import optimiser
from swashlab.design.optimise.search import open_storage
from swashlab.design.study.run import StudyContext, study_problem
from swashlab.design.study.schema import Study

SEED = 5
BUDGET = Budget(trials=96, batch_size=48, starts=2, max_iter=100)


def _study(method: str, objectives: list[dict], peak_db: float = 3.0, pm: bool = True) -> Study:
    margin = [{"metric": "phase_margin_deg", "min": 45.0}] if pm else []
    return Study.from_dict(
        {
            "study": {"name": "interop", "seed": SEED},
            "model": {"kind": "2mass"},
            "structure": {"sca": "P"},
            "variables": [
                # with K_ls above ~1 and a large K_P part of the box is unstable (checked below)
                {"name": "K_ls", "low": 0.02, "high": 3.0, "log": True, "start": 0.03},
                {"name": "K_P", "low": 0.0, "high": 30.0, "start": 0.2},
            ],
            "objectives": objectives,
            "constraints": [
                {"metric": "peak_db", "output": "x_R", "max": peak_db},
                *margin,
            ],
            "optimizer": {"method": method},
        }
    )


BANDWIDTH = {"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}
PEAK = {"metric": "peak_db", "output": "x_R", "direction": "minimize"}


def _run(folder: Path, method: str, objectives: list[dict], peak_db: float = 3.0, pm=True):
    ctx = StudyContext(_study(method, objectives, peak_db, pm))
    problem = study_problem(ctx, smooth=len(objectives) == 1)
    store = Store(open_storage("", folder), "interop", {"problem": method}, "journal")
    result = optimiser(method).run(problem, BUDGET, seed=SEED, store=store)
    return ctx, result


def _plain(folder: Path) -> optuna.Study:
    """The study as a user opens it: plain Optuna on the journal file, nothing of swashlab."""
    storage = JournalStorage(JournalFileBackend(str(folder / "optuna-journal.log")))
    return optuna.load_study(study_name="interop", storage=storage)


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    folder = tmp_path_factory.mktemp("interop")
    ctx, result = _run(folder, "optuna+ipopt", [BANDWIDTH])
    return folder, ctx, result


def test_plain_optuna_best_trial_is_the_ipopt_optimum(single):
    folder, ctx, result = single
    study = _plain(folder)
    best = study.best_trial  # raised "No feasible trials are completed yet" before
    assert best.user_attrs["source"] == "ipopt"
    assert result.best is not None
    assert [best.params[n] for n in ctx.variables] == list(result.best)
    # its value is the exact one-at-a-time evaluation's bandwidth of that design
    exact = evaluate(ctx.design([best.params[n] for n in ctx.variables]))
    assert exact.stable
    assert best.value == pytest.approx(exact.channels["x_R"].bandwidth_hz, rel=1e-9)
    assert best.user_attrs["metrics"]["x_R.peak_db"]["value"] == pytest.approx(
        exact.channels["x_R"].peak_db, rel=1e-9, abs=1e-9
    )
    assert all(c <= 1e-6 for c in best.system_attrs["constraints"])
    searched = [
        t
        for t in study.get_trials(states=(TrialState.COMPLETE,))
        if t.user_attrs.get("source") != "ipopt"
    ]
    assert len(searched) == BUDGET.trials  # the polished trial is not one of the budget
    feasible = [t.value for t in searched if all(c <= 0 for c in t.user_attrs["constraints"])]
    assert all(best.value >= v for v in feasible)


def test_objectives_are_named_and_metrics_carry_units(single):
    folder, _, result = single
    study = _plain(folder)
    assert study.metric_names == ["x_R.bandwidth_hz"]
    assert study.user_attrs["metric_units"] == {
        "x_R.bandwidth_hz": "Hz",
        "x_R.peak_db": "dB",
        "phase_margin_deg": "deg",
    }
    stable = [t for t in study.get_trials(states=(TrialState.COMPLETE,)) if t.user_attrs["stable"]]
    assert stable
    for t in stable:
        metrics = t.user_attrs["metrics"]
        assert metrics["x_R.bandwidth_hz"] == {"value": t.value, "unit": "Hz"}
        assert metrics["phase_margin_deg"]["unit"] == "deg"
        assert math.isfinite(metrics["x_R.peak_db"]["value"])
    assert result.record["optuna"]["trials_complete"] == BUDGET.trials


def test_unstable_designs_are_infeasible_without_a_finite_stand_in(single):
    folder, ctx, _ = single
    trials = _plain(folder).get_trials(states=(TrialState.COMPLETE,))
    unstable = [t for t in trials if not t.user_attrs["stable"]]
    assert len(unstable) >= 5, "the box must hold unstable designs for this test to mean much"
    for t in unstable:
        assert t.value == -math.inf  # the worst there is, never bandwidth 0
        assert t.system_attrs["constraints"][0] > 1.0  # stability first: 1 + max real pole
        assert t.user_attrs["unstable"].startswith("closed loop unstable")
        assert all(m["value"] is None for m in t.user_attrs["metrics"].values())
        assert not evaluate(ctx.design([t.params[n] for n in ctx.variables])).stable  # agreed
    assert not [t for t in trials if t.value == 0.0]  # the old sentinel is gone


def test_a_resumed_study_adds_the_optimum_once_and_keeps_its_record(single, tmp_path):
    folder, _, first = single
    _, again = _run(folder, "optuna+ipopt", [BANDWIDTH])
    assert again.resumed and again.best == first.best
    study = _plain(folder)
    polished = [t for t in study.get_trials() if t.user_attrs.get("source") == "ipopt"]
    assert len(polished) == 1
    assert again.record["optuna"]["trials_complete"] == BUDGET.trials
    assert again.record["optuna"]["trials_feasible"] == first.record["optuna"]["trials_feasible"]


def test_a_front_is_named_and_holds_feasible_finite_designs_only(tmp_path):
    # multi-objective studies run optuna-tpe / optuna-nsga2 (no IPOPT polish to add)
    ctx, result = _run(tmp_path, "optuna-nsga2", [BANDWIDTH, PEAK], peak_db=20.0, pm=False)
    study = _plain(tmp_path)
    assert study.metric_names == ["x_R.bandwidth_hz", "x_R.peak_db"]
    front = study.best_trials  # Optuna's own: feasible trials first when there are any
    assert front and len(front) == len(result.record["optuna"]["pareto"])
    for t in front:
        assert all(c <= 0 for c in t.system_attrs["constraints"])
        assert all(math.isfinite(v) for v in t.values)
    unstable = [
        t for t in study.get_trials(states=(TrialState.COMPLETE,)) if not t.user_attrs["stable"]
    ]
    assert unstable and all(t.values == [-math.inf, math.inf] for t in unstable)
    assert ctx.variables == tuple(front[0].params)


def _get(app, path: str) -> tuple[str, dict]:
    """One GET through the WSGI app, no server: status and JSON body."""
    from wsgiref.util import setup_testing_defaults

    environ: dict = {"PATH_INFO": path, "REQUEST_METHOD": "GET", "wsgi.input": io.BytesIO()}
    setup_testing_defaults(environ)
    status: list[str] = []
    body = b"".join(app(environ, lambda s, headers, exc_info=None: status.append(s)))
    return status[0], json.loads(body)


def test_optuna_dashboard_lists_the_study_with_named_objectives(single):
    from optuna_dashboard import wsgi

    folder, _, result = single
    storage = JournalStorage(JournalFileBackend(str(folder / "optuna-journal.log")))
    app = wsgi(storage)
    status, listed = _get(app, "/api/studies")
    assert status.startswith("200")
    (summary,) = [s for s in listed["study_summaries"] if s["study_name"] == "interop"]
    assert summary["directions"] == ["maximize"]
    status, detail = _get(app, f"/api/studies/{summary['study_id']}")
    assert status.startswith("200")
    assert detail["objective_names"] == ["x_R.bandwidth_hz"]
    polished = [
        t
        for t in detail["trials"]
        if {"key": "source", "value": "ipopt"} in t["user_attrs"]  # attrs shown as strings
    ]
    assert len(polished) == 1
    assert polished[0]["values"] == [_plain(folder).best_trial.value]
    assert all(c <= 1e-6 for c in polished[0]["constraints"])  # shown feasible
    unstable = [t for t in detail["trials"] if t.get("values") == ["-inf"]]
    assert unstable and all(t["constraints"][0] > 1.0 for t in unstable)  # shown infeasible
    assert len(detail["trials"]) == BUDGET.trials + 1
    assert result.best is not None


def test_the_documented_recipe_runs_as_printed(single, capsys):
    """docs/optuna.md's Python block, with its path and study name pointed at this study."""
    folder, ctx, result = single
    text = (Path(__file__).parents[2] / "docs" / "optuna.md").read_text(encoding="utf-8")
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    journal = 'journal = "studies/results/max-bandwidth/optuna-journal.log"'
    assert journal in code and 'name = "max-bandwidth"' in code
    code = code.replace(journal, f"journal = {str(folder / 'optuna-journal.log')!r}")
    code = code.replace('name = "max-bandwidth"', 'name = "interop"')
    namespace: dict = {}
    exec(compile(code, "docs/optuna.md", "exec"), namespace)
    best = namespace["best"]
    assert best.user_attrs["source"] == "ipopt"
    assert tuple(best.params[n] for n in ctx.variables) == result.best
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("['x_R.bandwidth_hz'] ") and "ipopt" in out[0]
    assert "'x_R.bandwidth_hz': (" in out[1] and "'Hz')" in out[1]
