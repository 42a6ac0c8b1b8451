"""Global and multi-objective search with Optuna, fed by the batched evaluation.

Trials are asked in batches, evaluated together by :class:`~swashlab.design.analysis.batch.
BatchEvaluator` and told back; constraints reach the samplers through ``constraints_func``
(values ≤ 0 are feasible). Results persist in an Optuna storage: by default a journal file in
the study's results folder (no server; measured here at 3–30 ms a trial against 70–150 ms for
SQLite), or any SQLAlchemy URL. Running a study again resumes it: completed trials are kept,
trials left RUNNING by a killed process are marked FAIL, and the budget counts completed trials;
the sampler's random state is stored after every batch, so a run stopped between two batches
and resumed draws what the run never stopped draws (:class:`OptunaSearch` is the back end).
"""

from __future__ import annotations

import base64
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState
from scipy.stats import qmc

from swashlab.design.optimise.base import (
    UNSTABLE_PENALTY,
    Candidates,
    ConstraintSpec,
    Evaluator,
    ObjectiveSpec,
    Optimiser,
    OptimiserResult,
    Outcome,
    Problem,
    Run,
    VariableSpec,
    constraint_matrix,
)
from swashlab.models import errors

__all__ = [
    "UNSTABLE_PENALTY",
    "ConstraintSpec",
    "ObjectiveSpec",
    "OptunaSearch",
    "PlanChanged",
    "VariableSpec",
    "constraint_matrix",
    "feasible_trials",
    "open_storage",
    "run_optuna",
    "screen",
]

SCREEN_SAMPLES = 4096


def open_storage(storage: str, results_dir: Path):
    """``""`` -> journal file in ``results_dir``; otherwise an SQLAlchemy URL."""
    if storage:
        return optuna.storages.RDBStorage(storage)
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    results_dir.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(str(results_dir / "optuna-journal.log")))


def _constraints_from_attrs(trial: optuna.trial.FrozenTrial) -> Sequence[float]:
    return trial.user_attrs["constraints"]


def _sampler(name: str, seed: int):
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    if name == "optuna-tpe":
        return optuna.samplers.TPESampler(
            seed=seed, constraints_func=_constraints_from_attrs, n_startup_trials=64
        )
    if name == "optuna-nsga2":
        return optuna.samplers.NSGAIISampler(
            seed=seed, constraints_func=_constraints_from_attrs, population_size=64
        )
    raise errors.BadInput(f"optimizer.method: unknown {name!r}")


def _fail_stale_trials(study: optuna.Study) -> int:
    stale = [t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))]
    for t in stale:
        study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
    return len(stale)


class PlanChanged(errors.PlanChanged):
    """The stored trials were made for another problem; ``changed`` names its parts."""

    def __init__(self, changed: Sequence[str]) -> None:
        self.changed = tuple(changed)
        super().__init__(
            f"the stored trials were made for a different problem ({', '.join(changed)} changed)"
        )


RANDOM_STATE_ATTR = "sampler_random_state"


def _random_states(sampler: optuna.samplers.BaseSampler) -> list[np.random.RandomState]:
    """The sampler's random generators (its own, then its random fallback's)."""
    found = []
    for owner in (sampler, getattr(sampler, "_random_sampler", None)):
        lazy = getattr(owner, "_rng", None)
        if lazy is not None:
            found.append(lazy.rng)
    return found


def _save_random_state(study: optuna.Study) -> None:
    """Store the sampler's generators after a batch, so a resumed run draws what this run
    would have drawn next (a fresh sampler would start its sequence again)."""
    states = []
    for rng in _random_states(study.sampler):
        kind, keys, pos, has_gauss, gauss = rng.get_state(legacy=True)
        packed = base64.b64encode(np.asarray(keys, "<u4").tobytes()).decode("ascii")
        states.append([kind, packed, int(pos), int(has_gauss), float(gauss)])
    study.set_user_attr(RANDOM_STATE_ATTR, states)


def _restore_random_state(study: optuna.Study) -> None:
    stored = study.user_attrs.get(RANDOM_STATE_ATTR)
    rngs = _random_states(study.sampler)
    if not stored or len(stored) != len(rngs):
        return
    for rng, (kind, packed, pos, has_gauss, gauss) in zip(rngs, stored, strict=True):
        keys = np.frombuffer(base64.b64decode(packed), "<u4").astype(np.uint32)
        rng.set_state((kind, keys, pos, has_gauss, gauss))


def _check_plan(storage, study_name: str, plan: dict[str, str]) -> None:
    try:
        study_id = storage.get_study_id_from_name(study_name)
    except KeyError:
        return
    stored = storage.get_study_user_attrs(study_id).get("plan")
    if stored is None:
        if storage.get_all_trials(study_id, deepcopy=False):
            raise PlanChanged(["unrecorded: made by an older swashlab"])
        return
    changed = [k for k in sorted({*stored, *plan}) if stored.get(k) != plan.get(k)]
    if changed:
        raise PlanChanged(changed)


def run_optuna(
    evaluator: Evaluator,
    variables: Sequence[VariableSpec],
    objectives: Sequence[ObjectiveSpec],
    constraints: Sequence[ConstraintSpec],
    *,
    storage,
    study_name: str,
    method: str,
    seed: int,
    trials: int,
    batch_size: int,
    progress: Callable[[int, int, optuna.Study], None] | None = None,
    plan: Mapping[str, str] | None = None,
) -> optuna.Study:
    """Run (or resume) the Optuna study until ``trials`` trials are complete.

    ``plan`` fingerprints what the trials' values mean (a hash per part of the problem); a
    stored study whose fingerprint differs raises :class:`PlanChanged` before any trial runs,
    so a resumed run never mixes trials of two different problems.
    """
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if plan is not None:
        _check_plan(storage, study_name, dict(plan))  # read-only: a refusal writes nothing
    study = optuna.create_study(
        study_name=study_name,
        storage=storage,
        sampler=_sampler(method, seed),
        directions=[o.direction for o in objectives],
        load_if_exists=True,
    )
    if plan is not None and "plan" not in study.user_attrs:
        study.set_user_attr("plan", dict(plan))
    _fail_stale_trials(study)
    _restore_random_state(study)
    distributions = {v.name: v.distribution() for v in variables}
    names = [v.name for v in variables]
    done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    while done < trials:
        batch = [study.ask(distributions) for _ in range(min(batch_size, trials - done))]
        try:
            values = np.array([[t.params[n] for n in names] for t in batch])
            out = evaluator.evaluate(values)
            violations = constraint_matrix(out, constraints)
            for k, trial in enumerate(batch):
                objective_values = []
                for o in objectives:
                    v = float(out[o.key][k])
                    objective_values.append(
                        v if out["stable"][k] and math.isfinite(v) else o.worst()
                    )
                trial.set_user_attr("constraints", [float(c) for c in violations[k]])
                trial.set_user_attr("stable", bool(out["stable"][k]))
                study.tell(trial, objective_values)
        except BaseException:
            for trial in batch:
                if study._storage.get_trial(trial._trial_id).state == TrialState.RUNNING:
                    study.tell(trial, state=TrialState.FAIL)
            raise
        done += len(batch)
        _save_random_state(study)
        if progress:
            progress(done, trials, study)
    return study


def feasible_trials(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """Completed trials whose every constraint (stability included) holds."""
    return [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if all(c <= 0 for c in t.user_attrs.get("constraints", [1.0]))
    ]


def _completed_trials(storage, study_name: str) -> int:
    try:
        study_id = storage.get_study_id_from_name(study_name)
    except KeyError:
        return 0
    return len(storage.get_all_trials(study_id, deepcopy=False, states=(TrialState.COMPLETE,)))


class OptunaSearch(Optimiser):
    """``optuna-tpe`` / ``optuna-nsga2``: batched Optuna search in a :class:`Store`, resumable.

    The candidates: with one objective, the feasible trials best first (or, when none is
    feasible, all completed trials least violated first); with several, the Pareto front (its
    feasible part when it has one).
    """

    def __init__(self, method: str) -> None:
        self.method = method

    def solve(self, run: Run) -> OptimiserResult:
        problem, budget, store = run.problem, run.budget, run.store
        if store is None:
            raise ValueError(f"{self.method} needs a store")
        resumed = _completed_trials(store.storage, store.study_name) > 0
        started = time.perf_counter()
        study = run_optuna(
            problem.evaluator,
            problem.variables,
            problem.objectives,
            problem.constraints,
            storage=store.storage,
            study_name=store.study_name,
            method=self.method,
            seed=run.seed,
            trials=budget.trials,
            batch_size=budget.batch_size,
            progress=run.progress,
            plan=store.plan,
        )
        seconds = time.perf_counter() - started
        trials = study.get_trials(deepcopy=False)
        complete = [t for t in trials if t.state.name == "COMPLETE"]
        feasible = feasible_trials(study)
        names = problem.names
        record: dict = {
            "method": self.method,
            "trials_complete": len(complete),
            "trials_feasible": len(feasible),
            "trials_failed": sum(t.state.name == "FAIL" for t in trials),
            "seconds": seconds,
            "storage": store.where,
        }
        if len(problem.objectives) == 1:
            sign = 1.0 if problem.objectives[0].direction == "maximize" else -1.0
            ranked = sorted(feasible, key=lambda t: -sign * t.values[0])
            if not ranked:  # least violated first
                ranked = sorted(complete, key=lambda t: max(t.user_attrs["constraints"]))
            history, best = [], -math.inf
            for t in sorted(complete, key=lambda t: t.number):
                if t in feasible or all(c <= 0 for c in t.user_attrs["constraints"]):
                    best = max(best, sign * t.values[0])
                history.append([t.number, sign * best if math.isfinite(best) else None])
            record["history"] = history
            chosen = ranked
        else:
            front = [t for t in study.best_trials if t in feasible] or study.best_trials
            record["pareto"] = [
                {
                    "variables": {n: t.params[n] for n in names},
                    "objectives": list(t.values),
                    "feasible": t in feasible,
                }
                for t in front
            ]
            record["all_trials"] = [
                {"objectives": list(t.values), "feasible": t in feasible} for t in complete
            ]
            chosen = front
        designs = tuple(tuple(float(t.params[n]) for n in names) for t in chosen)
        best_design = designs[0] if feasible and designs else None
        outcome = Outcome.BUDGET_EXHAUSTED if complete else Outcome.FAILED
        return OptimiserResult(
            candidates=(Candidates("optuna", designs),),
            best=best_design,
            outcome=outcome,
            solver_status=(
                f"{len(complete)} trials complete, {len(feasible)} feasible, "
                f"{record['trials_failed']} failed"
            ),
            resumed=resumed,
            seconds=seconds,
            record={"optuna": record},
        )


def screen(
    problem: Problem, count: int, seed: int, *, samples: int = SCREEN_SAMPLES
) -> list[list[float]]:
    """The best ``count`` of a batched Sobol screen of the box: least violated, then best in
    the first objective (uniform in log for the log variables).

    The feasible set can be a thin sliver of the box (the thesis's structure under a 1 dB rotor
    peak), which neither a few random IPOPT starts nor a short Optuna run reliably hits; a
    4096-point batched screen costs about a second.
    """
    if count <= 0:
        return []
    low, high = problem.bounds
    logs = np.array([v.log for v in problem.variables])
    u = qmc.Sobol(len(low), scramble=True, seed=seed).random(samples)
    safe_low, safe_high = np.where(logs, low, 1.0), np.where(logs, high, 1.0)
    log_values = np.exp(np.log(safe_low) + u * (np.log(safe_high) - np.log(safe_low)))
    values = np.where(logs, log_values, low + u * (high - low))
    out = problem.evaluator.evaluate(values)
    violation = np.clip(constraint_matrix(out, problem.constraints), 0.0, None).sum(axis=1)
    sign = 1.0 if problem.objectives[0].direction == "maximize" else -1.0
    objective = np.nan_to_num(sign * out[problem.objectives[0].key], nan=-np.inf)
    order = np.lexsort((-objective, violation))
    return [list(values[i]) for i in order[:count]]
