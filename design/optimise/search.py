"""Global and multi-objective search with Optuna, fed by the batched evaluation.

Trials are asked in batches, evaluated together by :class:`~swashlab.design.analysis.batch.
BatchEvaluator` and told back; constraints reach the samplers through ``constraints_func``
(values ≤ 0 are feasible). Results persist in an Optuna storage: by default a journal file in
the study's results folder (no server; measured here at 3–30 ms a trial against 70–150 ms for
SQLite), or any SQLAlchemy URL (:mod:`swashlab.design.optimise.storage`). Running a study again
resumes it: completed trials are kept, the RUNNING trials of a dead worker (never a live one's)
are failed and retried, and the budget counts completed trials; the sampler's random state is
stored after every batch is asked, and the draws of that batch a kill lost are enqueued again
in draw order at the next start, so a resumed single run is the run never stopped, trial for
trial (TPE; tests/study/test_kills.py) (:class:`OptunaSearch` is the back end). Several
workers may share one storage.
"""

from __future__ import annotations

import base64
import contextlib
import datetime
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState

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
from swashlab.design.optimise.screening import SCREEN_SAMPLES, sobol_screen
from swashlab.design.progress import Progress, as_progress
from swashlab.models import errors

__all__ = [
    "POLISHED_SOURCE",
    "UNSTABLE_PENALTY",
    "ConstraintSpec",
    "ObjectiveSpec",
    "OptunaSearch",
    "PlanChanged",
    "VariableSpec",
    "add_polished_trial",
    "constraint_matrix",
    "feasible_trials",
    "name_metrics",
    "open_storage",
    "run_optuna",
    "screen",
    "told_values",
    "trial_attrs",
]


def open_storage(storage: str, results_dir: Path):
    """``""`` -> journal file in ``results_dir``; otherwise an SQLAlchemy URL
    (:func:`swashlab.design.optimise.storage.open_storage`: checked, heartbeat on)."""
    from swashlab.design.optimise.storage import StorageSpec
    from swashlab.design.optimise.storage import open_storage as _open

    return _open(StorageSpec(storage, results_dir / "optuna-journal.log"))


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


def _state_key(slot: int) -> str:
    return RANDOM_STATE_ATTR if slot <= 0 else f"{RANDOM_STATE_ATTR}.{slot}"


def _save_random_state(study: optuna.Study, slot: int = 0, asked: Sequence[int] = ()) -> None:
    """Store the sampler's generators right after a batch is asked, with the batch's trial
    numbers, so a resumed run draws what this run would have drawn next (a fresh sampler
    would start its sequence again) and retries the asked trials that never completed."""
    states = []
    for rng in _random_states(study.sampler):
        kind, keys, pos, has_gauss, gauss = rng.get_state(legacy=True)
        packed = base64.b64encode(np.asarray(keys, "<u4").tobytes()).decode("ascii")
        states.append([kind, packed, int(pos), int(has_gauss), float(gauss)])
    study.set_user_attr(_state_key(slot), {"states": states, "asked": [int(n) for n in asked]})


def _stored_state(study: optuna.Study, slot: int = 0) -> dict:
    stored = study.user_attrs.get(_state_key(slot))
    if isinstance(stored, list):  # before workers: the states alone
        return {"states": stored, "asked": []}
    return stored or {"states": [], "asked": []}


def _restore_random_state(study: optuna.Study, slot: int = 0) -> None:
    stored = _stored_state(study, slot)["states"]
    rngs = _random_states(study.sampler)
    if not stored or len(stored) != len(rngs):
        return
    for rng, (kind, packed, pos, has_gauss, gauss) in zip(rngs, stored, strict=True):
        keys = np.frombuffer(base64.b64decode(packed), "<u4").astype(np.uint32)
        rng.set_state((kind, keys, pos, has_gauss, gauss))


def _ask(study: optuna.Study, distributions: Mapping, slot: int) -> optuna.Trial:
    """``study.ask(distributions)`` for the worker on ``slot``, the slot written with the trial:
    a new trial is created with it in one storage write, so a kill never leaves a RUNNING trial
    of no known worker (which every worker must leave alone for :data:`SLOTLESS_S`, and which
    held back the budget); a retry popped from the queue carries its original's slot until its
    own is written."""
    from swashlab.design.optimise.storage import SLOT_ATTR

    study._thread_local.cached_all_trials = None  # what study.ask does: read the storage anew
    trial_id = study._pop_waiting_trial_id()
    if trial_id is None:
        template = optuna.trial.FrozenTrial(
            number=-1,
            state=TrialState.RUNNING,
            value=None,
            datetime_start=datetime.datetime.now(),
            datetime_complete=None,
            params={},
            distributions={},
            user_attrs={},
            system_attrs={SLOT_ATTR: slot},
            intermediate_values={},
            trial_id=-1,
        )
        trial_id = study._storage.create_new_trial(study._study_id, template_trial=template)
    else:
        study._storage.set_trial_system_attr(trial_id, SLOT_ATTR, slot)
    trial = optuna.Trial(study, trial_id)
    for name, distribution in distributions.items():
        trial._suggest(name, distribution)
    return trial


def _original(trial: optuna.trial.FrozenTrial) -> int:
    """The number of the draw ``trial`` holds: its own, or that of the trial a retry retries."""
    return int(trial.system_attrs.get("failed_trial", trial.number))


def _is_retry(trial: optuna.trial.FrozenTrial) -> bool:
    return "failed_trial" in trial.system_attrs or "fixed_params" in trial.system_attrs


def _retry_lost(study: optuna.Study, asked: set[int]) -> list[int]:
    """Enqueue again, in draw order, every draw in ``asked`` (the last sampled batch, whose
    draws the saved random state has consumed) with no COMPLETE or RUNNING trial; returns them.

    Idempotent, so a kill at any point (between a trial's FAIL and its retry, or while a retry
    batch is being popped) is repaired by the next start. The WAITING retries of later draws
    are failed and enqueued again after the lost ones, so the queue, and with it the order in
    which the draws complete, is the draw order: TPE weighs trials by their order, so the
    resumed run then sees what the uninterrupted run saw. A draw told ``surplus`` (another
    worker took its place in the budget) is not retried."""
    families: dict[int, list[optuna.trial.FrozenTrial]] = {n: [] for n in asked}
    for t in study.get_trials(deepcopy=False):
        if _original(t) in families and not _polished(t):
            families[_original(t)].append(t)
    held = (TrialState.COMPLETE, TrialState.RUNNING)
    lost = [
        n
        for n, members in sorted(families.items())
        if members and not any(t.state in held or t.user_attrs.get("surplus") for t in members)
    ]
    if not lost:
        return []
    waiting = {n for n, m in families.items() if any(t.state == TrialState.WAITING for t in m)}
    again = sorted({*lost, *(n for n in waiting if n > lost[0])})
    from swashlab.design.optimise.storage import retry_callback

    retry = retry_callback(max_retry=None)  # a kill is no fault of the design's
    for n in again:
        members = sorted(families[n], key=lambda t: t.number)
        for t in members:
            if t.state == TrialState.WAITING:
                with contextlib.suppress(optuna.exceptions.UpdateFinishedTrialError):
                    study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        retry(study, study._storage.get_trial(members[-1]._trial_id))
    return again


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
    progress: Progress | Callable[[int, int, optuna.Study], None] | None = None,
    plan: Mapping[str, str] | None = None,
    lease=None,
) -> optuna.Study:
    """Run (or resume) the Optuna study until ``trials`` trials are complete.

    Several workers may run this on one storage at once, each with its own
    :class:`~swashlab.design.optimise.storage.Lease` (its slot picks its sampler stream): the
    budget is shared (a worker asks only what COMPLETE + RUNNING + WAITING leaves), a dead
    worker's RUNNING trials are failed and retried, and each returns when the budget is done.

    ``plan`` fingerprints what the trials' values mean (a hash per part of the problem); a
    stored study whose fingerprint differs raises :class:`PlanChanged` before any trial runs,
    so a resumed run never mixes trials of two different problems. ``progress`` gets a step
    after every batch with the feasible count and the best feasible value of each objective.
    """
    progress = as_progress(progress)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if plan is not None:
        _check_plan(storage, study_name, dict(plan))  # read-only: a refusal writes nothing
    from swashlab.design.optimise.storage import SLOT_ATTR, Heartbeat, fail_stale, retry_callback

    slot = 0 if lease is None else lease.claim()
    sampler = _sampler(method, seed if slot == 0 else seed + 7919 * slot)
    try:
        study = optuna.create_study(
            study_name=study_name,
            storage=storage,
            sampler=sampler,
            directions=[o.direction for o in objectives],
            load_if_exists=True,
        )
    except optuna.exceptions.DuplicatedStudyError:  # another worker created it meanwhile
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
    if plan is not None and "plan" not in study.user_attrs:
        study.set_user_attr("plan", dict(plan))
    name_metrics(study, objectives, constraints)
    numbered = {t.number: t for t in study.get_trials(deepcopy=False)}
    asked = {  # the draws of the last sampled batch (older records may hold retries' numbers)
        _original(numbered[n]) if n in numbered else n for n in _stored_state(study, slot)["asked"]
    }

    def not_retried_here(trial) -> bool:  # this slot's draws: asked after the last saved state
        # (the sampler draws them again) or in it (_retry_lost enqueues them in draw order);
        # any worker's trial killed while asked (a parameter missing): never evaluated, drawn anew
        if len(trial.params) < len(variables):
            return True
        mine = trial.system_attrs.get(SLOT_ATTR, slot) == slot  # no slot yet: killed at once
        return mine and (not _is_retry(trial) or _original(trial) in asked)

    # no start-up cleanup of live workers' trials: only dead ones (no lease: this one alone)
    fail_stale(study, lease, not_retried_here, takeover=True)
    _retry_lost(study, asked)
    _restore_random_state(study, slot)
    distributions = {v.name: v.distribution() for v in variables}
    names = [v.name for v in variables]
    done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    beat = Heartbeat(study._storage)
    progress.phase(method, trials, "trials")
    if done:
        progress.note(f"{method}: resumed at {done} completed trials")
    tally = _Tally(objectives, [t for t in study.get_trials(deepcopy=False) if t.values])
    while True:
        if lease is not None:  # a trial without a slot is this slot's earlier life's or
            fail_stale(study, lease, not_retried_here)  # another dead worker's: drawn again
        counts = dict.fromkeys(TrialState, 0)
        for t in study.get_trials(deepcopy=False):
            if t.user_attrs.get("source") != POLISHED_SOURCE:  # not a trial of the budget
                counts[t.state] += 1
        done = counts[TrialState.COMPLETE]
        if done >= trials:
            break
        waiting, running = counts[TrialState.WAITING], counts[TrialState.RUNNING]
        running -= sum(  # a trial without a slot is dead or about to get one: not in the batch
            SLOT_ATTR not in t.system_attrs
            for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        )
        # a retry batch holds retries only, so the sampler then sees what it saw unstopped
        size = min(batch_size, waiting if waiting else trials - done - running)
        if size <= 0:  # the rest of the budget runs in other workers: wait for it
            time.sleep(0.2)
            continue
        batch = []
        try:
            for _ in range(size):
                trial = _ask(study, distributions, slot)
                beat.add(trial._trial_id)
                batch.append(trial)
            # saved right after the ask: a kill from here on retries them (a batch of retries
            # only draws nothing: the saved state and its draws stay until they complete)
            drawn = [t.number for t in batch if not _is_retry(t._cached_frozen_trial)]
            if drawn:
                asked = set(drawn) | (asked if len(drawn) < len(batch) else set())
                _save_random_state(study, slot, sorted(asked))
            batch = _within_budget(study, batch, trials, beat)
            if not batch:
                continue
            values = np.array([[t.params[n] for n in names] for t in batch])
            out = evaluator.evaluate(values)
            violations = constraint_matrix(out, constraints)
            for k, trial in enumerate(batch):
                objective_values = told_values(objectives, out, k)
                attrs = trial_attrs(objectives, constraints, out, violations, k)
                try:
                    for key, value in attrs.items():
                        trial.set_user_attr(key, value)
                    study.tell(trial, objective_values)
                except optuna.exceptions.UpdateFinishedTrialError:
                    continue  # failed by another worker that took this one for dead: retried
                finally:
                    beat.trials.discard(trial._trial_id)
                tally.add(objective_values, violations[k])
        except BaseException:
            beat.stop()
            for trial in batch:  # an error (not a kill): fail, and retry what the sampler won't
                frozen = study._storage.get_trial(trial._trial_id)
                if frozen.state == TrialState.RUNNING:
                    study.tell(trial, state=TrialState.FAIL)
                    if not not_retried_here(frozen):
                        retry_callback()(study, study._storage.get_trial(trial._trial_id))
            _retry_lost(study, asked)
            raise
        progress.step(done + len(batch), study, **tally.shown())
    beat.stop()
    return study


class _Tally:
    """The feasible count and each objective's best feasible value so far (for progress)."""

    def __init__(self, objectives: Sequence[ObjectiveSpec], trials) -> None:
        self.objectives = list(objectives)
        self.feasible = 0
        self.best = [math.nan] * len(self.objectives)
        for t in trials:
            self.add(t.values, t.user_attrs.get("constraints", [1.0]))

    def add(self, values: Sequence[float], violations: Sequence[float]) -> None:
        """Count one told trial."""
        if not all(c <= 0 for c in violations):
            return
        self.feasible += 1
        for i, (o, v) in enumerate(zip(self.objectives, values, strict=True)):
            better = max if o.direction == "maximize" else min
            self.best[i] = v if math.isnan(self.best[i]) else better(self.best[i], v)

    def shown(self) -> dict[str, object]:
        """What the progress line shows: ``best <metric>`` per objective, then ``feasible``."""
        out: dict[str, object] = {
            f"best {o.key}": b for o, b in zip(self.objectives, self.best, strict=True)
        }
        out["feasible"] = self.feasible
        return out


def _within_budget(study: optuna.Study, batch: list, trials: int, beat) -> list:
    """The trials of ``batch`` among the first ``trials`` live (COMPLETE, RUNNING, WAITING) by
    number; the others, asked by two workers at once for the same place, are told FAIL with
    the user attribute ``surplus`` (so COMPLETE never exceeds the budget)."""
    live = sorted(
        t.number
        for t in study.get_trials(
            deepcopy=False,
            states=(TrialState.COMPLETE, TrialState.RUNNING, TrialState.WAITING),
        )
        if t.user_attrs.get("source") != POLISHED_SOURCE
    )
    allowed = set(live[:trials])
    kept = []
    for trial in batch:
        if trial.number in allowed:
            kept.append(trial)
            continue
        trial.set_user_attr("surplus", True)
        study.tell(trial, state=TrialState.FAIL)
        beat.trials.discard(trial._trial_id)
    return kept


POLISHED_SOURCE = "ipopt"
"""User attribute ``source`` of the trial :func:`add_polished_trial` adds (not of the budget)."""


def _polished(trial: optuna.trial.FrozenTrial) -> bool:
    return trial.user_attrs.get("source") == POLISHED_SOURCE


def _unit(key: str) -> str:
    from swashlab.design.analysis.registry import REGISTRY

    metric, _ = REGISTRY.metric_of_key(key)
    return metric.unit if metric is not None else ""


def name_metrics(
    study: optuna.Study,
    objectives: Sequence[ObjectiveSpec],
    constraints: Sequence[ConstraintSpec] = (),
) -> None:
    """Name the study's objectives (``study.metric_names``: the batch keys, unit in the name,
    e.g. ``x_R.bandwidth_hz``) and store every objective's and constraint's unit as the study
    attribute ``metric_units``, so plain Optuna and optuna-dashboard show names, not
    "Objective 0". Written only when missing (one storage write per study, not per run)."""
    names = [o.key for o in objectives]
    if study.metric_names != names:
        study.set_metric_names(names)
    units = {key: _unit(key) for key in dict.fromkeys([*names, *(c.key for c in constraints)])}
    if study.user_attrs.get("metric_units") != units:
        study.set_user_attr("metric_units", units)


def told_values(objectives: Sequence[ObjectiveSpec], out: Mapping, k: int) -> list[float]:
    """Design ``k``'s objective values as told to Optuna: the metric, or the worst value there
    is (-inf when maximised, +inf when minimised) when it has none (unstable, no crossing).
    Never a finite stand-in: such a design is infeasible in its ``constraints`` (stability
    first), so the constrained samplers (TPE, NSGA-II) rank it by its violation alone and its
    values never enter a comparison; optuna-dashboard shows them as inf."""
    stable = bool(out["stable"][k])
    told = []
    for o in objectives:
        v = float(out[o.key][k])
        if stable and math.isfinite(v):
            told.append(v)
        else:
            told.append(-math.inf if o.direction == "maximize" else math.inf)
    return told


def trial_attrs(
    objectives: Sequence[ObjectiveSpec],
    constraints: Sequence[ConstraintSpec],
    out: Mapping,
    violations: np.ndarray,
    k: int,
) -> dict[str, object]:
    """Design ``k``'s user attributes: ``constraints`` (what ``constraints_func`` returns:
    stability, then each constraint; ≤ 0 holds), ``stable``, ``metrics`` (each objective's and
    constraint's value with its unit; None where the design has none) and, for an unstable
    design, ``unstable`` (why, with its largest pole's real part)."""
    stable = bool(out["stable"][k])
    metrics: dict[str, dict[str, object]] = {}
    for key in dict.fromkeys([*(o.key for o in objectives), *(c.key for c in constraints)]):
        v = float(out[key][k])
        metrics[key] = {"value": v if stable and math.isfinite(v) else None, "unit": _unit(key)}
    attrs: dict[str, object] = {
        "constraints": [float(c) for c in violations[k]],
        "stable": stable,
        "metrics": metrics,
    }
    if not stable:
        pole = float(out["max_real_pole"][k])
        attrs["unstable"] = f"closed loop unstable: largest pole real part {pole:+.4g} 1/s"
    return attrs


def add_polished_trial(
    store,
    problem: Problem,
    design: Sequence[float],
    *,
    source: str = POLISHED_SOURCE,
) -> optuna.trial.FrozenTrial | None:
    """Add the polished optimum ``design`` to the search's study in ``store`` as a COMPLETE
    trial (user attribute ``source``; its values, metrics and constraints evaluated like every
    trial's, the constraints also where ``study.best_trial`` reads them), so plain Optuna's
    ``best_trial`` / ``best_trials`` return it. Once: a trial of the same source and
    parameters already there is returned instead. None when the store has no such study (the
    quick budget runs no search). The budget and the record's trial counts leave it out."""
    try:
        study = optuna.load_study(
            study_name=store.study_name,
            storage=store.storage,
            sampler=optuna.samplers.RandomSampler(),
        )
    except KeyError:
        return None
    names = problem.names
    params = {n: float(v) for n, v in zip(names, design, strict=True)}
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if t.user_attrs.get("source") == source and t.params == params:
            return t
    out = problem.evaluator.evaluate(np.array([list(params.values())], float))
    violations = constraint_matrix(out, problem.constraints)
    attrs = trial_attrs(problem.objectives, problem.constraints, out, violations, 0)
    attrs["source"] = source
    trial = optuna.trial.create_trial(
        params=params,
        distributions={v.name: v.distribution() for v in problem.variables},
        values=told_values(problem.objectives, out, 0),
        user_attrs=attrs,
        system_attrs={"constraints": attrs["constraints"]},
    )
    study.add_trial(trial)
    return study.get_trials(deepcopy=False)[-1]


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
            lease=store.lease,
        )
        seconds = time.perf_counter() - started
        trials = study.get_trials(deepcopy=False)
        complete = [t for t in trials if t.state.name == "COMPLETE" and not _polished(t)]
        feasible = [t for t in feasible_trials(study) if not _polished(t)]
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
    return sobol_screen(problem, seed, samples=samples).best(count)
