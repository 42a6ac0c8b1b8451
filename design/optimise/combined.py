"""``optuna+ipopt``: a batched search, then a gradient polish from its best points.

On a nominal problem IPOPT starts from the search's candidates when the search found a feasible
trial (else from the screen alone); on a robust one the exchange loop starts from the search's
first candidate. The result has both stages' candidates, the search's first; the polished
optimum is also added to the search's Optuna study as a trial of source "ipopt"
(:func:`~swashlab.design.optimise.search.add_polished_trial`). At the quick
budget of a nominal single-objective problem the search is skipped and IPOPT starts from the
batched screen (:data:`QUICK_REASON` says why); the search's record then has its sampler's
cost per trial beside the evaluations' (``sampler_seconds_per_trial``).
"""

from __future__ import annotations

import dataclasses
import time

from swashlab.design.optimise.base import (
    Optimiser,
    OptimiserResult,
    Outcome,
    Run,
    best_feasible,
)
from swashlab.design.progress import events_only

__all__ = ["QUICK_REASON", "SearchThenPolish", "polish_run"]


def polish_run(run: Run, starts) -> Run:
    """The polish stage of ``run``: from ``starts``, without the search's store; it reports to
    the same progress, except an older ``f(done, total, state)`` callback, which counts the
    search's batches only."""
    return dataclasses.replace(
        run,
        problem=run.problem.with_starts(starts),
        store=None,
        progress=events_only(run.progress),
    )


class SearchThenPolish(Optimiser):
    """``search`` (which gets the store and the progress), then ``polish`` on a nominal problem
    or ``robust_polish`` on a robust one; the polish's candidates are labelled ``polish_source``.
    """

    def __init__(
        self,
        search: Optimiser,
        polish: Optimiser,
        robust_polish: Optimiser,
        polish_source: str = "ipopt polish",
    ) -> None:
        self.search = search
        self.polish = polish
        self.robust_polish = robust_polish
        self.polish_source = polish_source

    def solve(self, run: Run) -> OptimiserResult:
        started = time.perf_counter()
        problem = run.problem
        if run.budget.quick and not problem.sample_names and len(problem.objectives) == 1:
            return self._screen_then_polish(run, started)
        timed = _TimedEvaluator(problem.evaluator)
        first = self.search.solve(
            dataclasses.replace(run, problem=dataclasses.replace(problem, evaluator=timed))
        )
        if first.record.get("optuna") and timed.calls:
            optuna = first.record["optuna"]
            trials = max(int(optuna.get("trials_complete", 0)), 1)
            optuna["evaluate_seconds"] = timed.seconds
            # what the sampler and the storage cost per trial, beside the evaluations
            optuna["sampler_seconds_per_trial"] = (optuna["seconds"] - timed.seconds) / trials
            optuna["evaluate_seconds_per_trial"] = timed.seconds / trials
        found = first.candidates[0].designs
        if problem.sample_names:
            polish = self.robust_polish.solve(polish_run(run, found[:1]))
            polished = polish.candidates
        else:
            seeds = found if first.best is not None else ()
            polish = self.polish.solve(polish_run(run, seeds))
            polished = tuple(
                dataclasses.replace(c, source=self.polish_source) for c in polish.candidates
            )
        if run.store is not None and polish.best is not None:  # plain Optuna's best_trial
            from swashlab.design.optimise.search import add_polished_trial

            add_polished_trial(run.store, problem, polish.best)
        bests = [b for b in (polish.best, first.best) if b is not None]
        if first.outcome == Outcome.FAILED and polish.outcome != Outcome.CONVERGED:
            outcome = Outcome.FAILED
        else:
            outcome = polish.outcome
        return OptimiserResult(
            candidates=first.candidates + polished,
            best=best_feasible(problem, bests),
            outcome=outcome,
            solver_status=f"search: {first.solver_status}; polish: {polish.solver_status}",
            resumed=first.resumed,
            seconds=time.perf_counter() - started,
            record={**first.record, **polish.record},
        )

    def _screen_then_polish(self, run: Run, started: float) -> OptimiserResult:
        """The quick budget of a nominal problem: IPOPT from the best points of the batched
        screen (:mod:`~swashlab.design.optimise.screening`), no search trials."""
        polish = self.polish.solve(polish_run(run, ()))
        polished = tuple(
            dataclasses.replace(c, source=self.polish_source) for c in polish.candidates
        )
        record = dict(polish.record)
        screen = (record.get("ipopt") or {}).get("screen")
        record["global_phase"] = {
            **(screen or {"method": "none"}),
            "reason": QUICK_REASON,
        }
        return OptimiserResult(
            candidates=polished,
            best=best_feasible(run.problem, [polish.best] if polish.best else []),
            outcome=polish.outcome,
            solver_status=f"quick: screen and polish; polish: {polish.solver_status}",
            resumed=False,
            seconds=time.perf_counter() - started,
            record=record,
        )


QUICK_REASON = (
    "quick budget of a nominal problem: the batched Sobol screen feeds IPOPT, no search trials"
    " (measured, benchmarks/bench_studies.py: the quick TPE trials found no feasible design of"
    " max-bandwidth-extended and took most of the run; IPOPT from the screen reached the"
    " optimum from every start)"
)


class _TimedEvaluator:
    """An evaluator that adds up its wall time [s], so a search's own cost (sampler, storage)
    per trial is the search's time less this."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.calls = 0

    def evaluate(self, values, *args, **kwargs):
        started = time.perf_counter()
        try:
            return self.inner.evaluate(values, *args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - started
            self.calls += 1

    def __getattr__(self, name: str):
        return getattr(self.inner, name)
