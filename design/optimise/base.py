"""The optimiser contract: what every back end takes, what it returns, and what it promises.

An :class:`Optimiser` gets a :class:`Problem` (bounded variables, objectives and constraints as
batch-evaluation keys, a batched evaluator, optional starts, the smooth form for gradient back
ends), a :class:`Budget`, a seed and, when it persists its work, a :class:`Store`. It returns an
:class:`OptimiserResult`. The promises, checked for every registered back end by
``tests/contracts/test_optimisers.py``:

- ``best`` is None or a design inside the bounds that meets every constraint of the problem in
  the batched check (within :data:`FEASIBILITY_RTOL`), so also in the exact one-at-a-time
  evaluation to that tolerance; ``candidates`` are what the study re-evaluates exactly;
- ``outcome`` says converged / budget exhausted / failed / evaluated (no search), with the
  solver's own words in ``solver_status``;
- the same problem, budget and seed give the same result, bit for bit;
- a ``resumable`` back end run again on the same store continues where it stopped (``resumed``
  is True): stopped between two batches and resumed, it returns what the run that was never
  stopped returns.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from swashlab.design.progress import SILENT, Progress, as_progress

if TYPE_CHECKING:
    from swashlab.design.optimise.ipopt import BandwidthProblem

__all__ = [
    "FEASIBILITY_RTOL",
    "UNSTABLE_PENALTY",
    "Budget",
    "Candidates",
    "ConstraintSpec",
    "Evaluator",
    "NoSearch",
    "ObjectiveSpec",
    "Optimiser",
    "OptimiserResult",
    "Outcome",
    "Problem",
    "Progress",
    "Run",
    "Store",
    "VariableSpec",
    "best_feasible",
    "constraint_matrix",
]

UNSTABLE_PENALTY = 1e3
FEASIBILITY_RTOL = 1e-6
"""A constraint holds within this fraction of its bound (IPOPT meets active ones to 1e-8)."""


@dataclass(frozen=True)
class VariableSpec:
    """One design variable: its name and bounds, sampled on a log scale when ``log``."""

    name: str
    low: float
    high: float
    log: bool = False

    def distribution(self):
        """The Optuna distribution of this variable."""
        import optuna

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
    """``min ≤ value(key) ≤ max`` on a batch-evaluation array (either bound may be None)."""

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


class Evaluator(Protocol):
    """Batched metrics: ``evaluate`` maps (N, n_variables) designs to arrays keyed by metric,
    with ``stable`` and ``max_real_pole`` among them (a :class:`BatchEvaluator` or its robust
    worst case)."""

    def evaluate(self, values: np.ndarray) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True)
class Problem:
    """What to optimise.

    ``evaluator`` may be None only for the back end that does not search (``none``);
    ``smooth`` is the gradient form (maximise a bandwidth under smooth constraints), needed by
    the IPOPT back ends only; ``starts`` are designs to start from (IPOPT uses half of its
    start budget on them); ``sample_names`` is non-empty for a robust problem: the plant
    parameters whose samples the evaluator takes the worst case over.
    """

    variables: tuple[VariableSpec, ...]
    objectives: tuple[ObjectiveSpec, ...]
    constraints: tuple[ConstraintSpec, ...]
    evaluator: Evaluator | None
    starts: tuple[tuple[float, ...], ...] = ()
    smooth: BandwidthProblem | None = None
    sample_names: tuple[str, ...] = ()

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([v.low for v in self.variables], float),
            np.array([v.high for v in self.variables], float),
        )

    def with_starts(self, starts: Sequence[Sequence[float]]) -> Problem:
        return _replace(self, starts=tuple(tuple(map(float, s)) for s in starts))


def _replace(problem: Problem, **changes) -> Problem:
    import dataclasses

    return dataclasses.replace(problem, **changes)


@dataclass(frozen=True)
class Budget:
    """How much work: completed trials of a batched search (counted across resumes) and their
    batch size; gradient starts and IPOPT iterations per start."""

    trials: int = 0
    batch_size: int = 64
    starts: int = 0
    max_iter: int = 200
    quick: bool = False
    """The quick budget (``--quick``): a back end may choose a cheaper global phase for it
    (``optuna+ipopt`` on a nominal problem screens instead of running its trials)."""


@dataclass(frozen=True)
class Store:
    """Where a resumable back end keeps its work: an Optuna storage, the study's name in it,
    the plan fingerprint that must match to resume, how the record names the storage, and the
    worker's :class:`~swashlab.design.optimise.storage.Lease` (None: no stale-trial handling)."""

    storage: Any
    study_name: str
    plan: Mapping[str, str] | None = None
    where: str = ""
    lease: Any = None


class Outcome(enum.StrEnum):
    CONVERGED = "converged"
    BUDGET_EXHAUSTED = "budget exhausted"
    FAILED = "failed"
    EVALUATED = "evaluated"
    """No search: the starts as given."""


@dataclass(frozen=True)
class Candidates:
    """Designs from one stage of a run, in the order the study re-evaluates them exactly."""

    source: str
    designs: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class OptimiserResult:
    """What a run returns; ``record`` is the lab record's ``optimizer_status`` part, keyed by
    stage (``optuna``, ``ipopt``, ``ipopt_exchange``)."""

    candidates: tuple[Candidates, ...]
    best: tuple[float, ...] | None
    outcome: Outcome
    solver_status: str
    resumed: bool
    seconds: float
    record: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Run:
    """One call of a back end: what :meth:`Optimiser.run` was given."""

    problem: Problem
    budget: Budget
    seed: int
    store: Store | None = None
    progress: Progress = SILENT
    """Where the back end reports its phases, steps and events (:mod:`swashlab.design.progress`);
    raising from it stops the run."""


class Optimiser(ABC):
    """A back end; what it can take (several objectives, a robust problem, a store) is declared
    beside its name in :data:`~swashlab.design.optimise.registry.OPTIMISERS`."""

    def run(
        self,
        problem: Problem,
        budget: Budget,
        *,
        seed: int,
        store: Store | None = None,
        progress: Progress | Callable[[int, int, Any], None] | None = None,
    ) -> OptimiserResult:
        """Optimise ``problem`` within ``budget``; the module docstring lists the promises.

        ``progress`` is a :class:`~swashlab.design.progress.Progress` or the older callback
        ``f(done, total, state)``, called after each batch (None: silent)."""
        return self.solve(Run(problem, budget, seed, store, as_progress(progress)))

    @abstractmethod
    def solve(self, run: Run) -> OptimiserResult:
        """The back end's work for one :class:`Run`."""


def best_feasible(problem: Problem, designs: Sequence[Sequence[float]]) -> tuple[float, ...] | None:
    """The design best in the first objective among ``designs`` that meet every constraint in
    the problem's batched check; the earlier one on a tie, None if none does."""
    if not designs:
        return None
    values = np.array([list(d) for d in designs], float).reshape(len(designs), -1)
    out = problem.evaluator.evaluate(values)
    ok = (constraint_matrix(out, problem.constraints) <= FEASIBILITY_RTOL).all(axis=1)
    if not ok.any():
        return None
    if problem.objectives:
        o = problem.objectives[0]
        sign = 1.0 if o.direction == "maximize" else -1.0
        score = np.nan_to_num(sign * np.asarray(out[o.key], float), nan=-math.inf)
    else:
        score = np.zeros(len(designs))
    score = np.where(ok, score, -math.inf)
    return tuple(float(x) for x in values[int(np.argmax(score))])


class NoSearch(Optimiser):
    """``none``: the problem's first start (or the fixed design, with no variables) as given."""

    def solve(self, run: Run) -> OptimiserResult:
        problem = run.problem
        if problem.variables:
            candidates = Candidates("start values", problem.starts[:1])
        else:
            candidates = Candidates("the study's fixed design", ((),))
        checkable = problem.variables and problem.evaluator is not None
        best = best_feasible(problem, candidates.designs) if checkable else None
        return OptimiserResult(
            (candidates,), best, Outcome.EVALUATED, "no search: the start values", False, 0.0
        )
