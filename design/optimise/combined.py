"""``optuna+ipopt``: a batched search, then a gradient polish from its best points.

On a nominal problem IPOPT starts from the search's candidates when the search found a feasible
trial (else from the screen alone); on a robust one the exchange loop starts from the search's
first candidate. The result has both stages' candidates, the search's first.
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

__all__ = ["SearchThenPolish", "polish_run"]


def polish_run(run: Run, starts) -> Run:
    """The polish stage of ``run``: from ``starts``, without the search's store and progress."""
    return dataclasses.replace(
        run, problem=run.problem.with_starts(starts), store=None, progress=None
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
        first = self.search.solve(run)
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
