"""The optimiser registry: every back end a study can name, with what it can take.

A study's ``optimizer.method`` is looked up here (the study schema accepts exactly these names);
adding a back end means adding an entry and passing ``tests/contracts/test_optimisers.py``.
The back ends are imported when first used, so reading a study file does not load CasADi or
Optuna.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

from swashlab.design.optimise.base import NoSearch, Optimiser

__all__ = ["OPTIMISERS", "Entry", "optimiser"]


@dataclass(frozen=True)
class Entry:
    """A registered back end.

    ``multi_objective``: takes several objectives; ``robust``: takes a robust problem (worst
    case over plant samples); ``resumable``: keeps its work in a store and resumes from it;
    ``searches``: False for the one back end that evaluates the start values as given;
    ``gradient``: needs the problem's smooth form (IPOPT); ``budget``: the counts of the
    :class:`~swashlab.design.optimise.base.Budget` it spends (``trials``, ``starts``).
    """

    name: str
    build: Callable[[], Optimiser]
    multi_objective: bool = False
    robust: bool = False
    resumable: bool = False
    searches: bool = True
    gradient: bool = False
    budget: tuple[str, ...] = ()


def _ipopt() -> Optimiser:
    from swashlab.design.optimise.ipopt import IpoptMultiStart

    return IpoptMultiStart()


def _optuna(method: str) -> Callable[[], Optimiser]:
    def build() -> Optimiser:
        from swashlab.design.optimise.search import OptunaSearch

        return OptunaSearch(method)

    return build


def _optuna_ipopt() -> Optimiser:
    from swashlab.design.optimise.combined import SearchThenPolish
    from swashlab.design.optimise.ipopt import IpoptMultiStart
    from swashlab.design.optimise.robust import RobustExchange
    from swashlab.design.optimise.search import OptunaSearch

    return SearchThenPolish(OptunaSearch("optuna-tpe"), IpoptMultiStart(), RobustExchange())


OPTIMISERS: dict[str, Entry] = {
    e.name: e
    for e in (
        Entry("none", NoSearch, searches=False),
        Entry("ipopt", _ipopt, gradient=True, budget=("starts",)),
        Entry(
            "optuna-tpe",
            _optuna("optuna-tpe"),
            multi_objective=True,
            robust=True,
            resumable=True,
            budget=("trials",),
        ),
        Entry(
            "optuna-nsga2",
            _optuna("optuna-nsga2"),
            multi_objective=True,
            resumable=True,
            budget=("trials",),
        ),
        Entry(
            "optuna+ipopt",
            _optuna_ipopt,
            robust=True,
            resumable=True,
            gradient=True,
            budget=("trials", "starts"),
        ),
    )
}
"""Name → back end, in the order the schema lists the names."""


@cache
def optimiser(name: str) -> Optimiser:
    """The back end registered as ``name`` (KeyError if there is none)."""
    return OPTIMISERS[name].build()
