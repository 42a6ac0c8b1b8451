"""Global and multi-objective search with Optuna, fed by the batched evaluation.

Trials are asked in batches, evaluated together by :class:`~swashlab.design.analysis.batch.
BatchEvaluator` and told back; constraints reach the samplers through ``constraints_func``
(values ≤ 0 are feasible). Results persist in an Optuna storage: by default a journal file in
the study's results folder (no server; measured here at 3–30 ms a trial against 70–150 ms for
SQLite), or any SQLAlchemy URL. Running a study again resumes it: completed trials are kept,
trials left RUNNING by a killed process are marked FAIL, and the budget counts completed trials.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState

from swashlab.design.analysis.batch import BatchEvaluator

__all__ = [
    "ConstraintSpec",
    "ObjectiveSpec",
    "PlanChanged",
    "VariableSpec",
    "constraint_matrix",
    "feasible_trials",
    "open_storage",
    "run_optuna",
]

UNSTABLE_PENALTY = 1e3


@dataclass(frozen=True)
class VariableSpec:
    name: str
    low: float
    high: float
    log: bool = False

    def distribution(self) -> optuna.distributions.FloatDistribution:
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.log)


@dataclass(frozen=True)
class ObjectiveSpec:
    """``key`` names a batch-evaluation array, e.g. ``x_R.bandwidth_hz``."""

    key: str
    direction: str  # "maximize" | "minimize"

    def worst(self) -> float:
        """The value an unstable design gets: no bandwidth, an enormous peak."""
        return 0.0 if self.direction == "maximize" else UNSTABLE_PENALTY


@dataclass(frozen=True)
class ConstraintSpec:
    key: str
    min: float | None = None
    max: float | None = None

    def violation(self, values: np.ndarray) -> np.ndarray:
        """≤ 0 when satisfied, relative to the bound's size; nan (no value) is a violation."""
        out = np.full(values.shape, -np.inf)
        with np.errstate(invalid="ignore"):
            if self.max is not None:
                out = np.maximum(out, (values - self.max) / max(abs(self.max), 1e-12))
            if self.min is not None:
                out = np.maximum(out, (self.min - values) / max(abs(self.min), 1e-12))
        return np.nan_to_num(out, nan=UNSTABLE_PENALTY, posinf=UNSTABLE_PENALTY, neginf=-1.0)


def constraint_matrix(out: dict[str, np.ndarray], constraints: Sequence[ConstraintSpec]):
    """(N, 1 + m) violations: stability first (max real pole), then each constraint."""
    stable = out["stable"]
    columns = [np.where(stable, -1.0, 1.0 + np.maximum(out["max_real_pole"], 0.0))]
    for c in constraints:
        columns.append(np.where(stable, c.violation(out[c.key]), UNSTABLE_PENALTY))
    return np.column_stack(columns)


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
    raise ValueError(f"optimizer.method: unknown {name!r}")


def _fail_stale_trials(study: optuna.Study) -> int:
    stale = [t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))]
    for t in stale:
        study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
    return len(stale)


class PlanChanged(ValueError):
    """The stored trials were made for another problem; ``changed`` names its parts."""

    def __init__(self, changed: Sequence[str]) -> None:
        self.changed = tuple(changed)
        super().__init__(
            f"the stored trials were made for a different problem ({', '.join(changed)} changed)"
        )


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
    evaluator: BatchEvaluator,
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
