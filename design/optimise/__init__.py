"""Optimisers: the search for the best design within bounds and constraints.

:mod:`.base` is the contract every back end keeps (what it takes, returns and promises) and
:mod:`.registry` names them (``OPTIMISERS``, what ``optimizer.method`` chooses from):
:mod:`.ipopt` (multi-start IPOPT with exact CasADi derivatives, one model or several),
:mod:`.search` (Optuna TPE and NSGA-II, batched, persisted and resumable) and :mod:`.robust`
(the worst case over a set of plant samples, by an exchange loop around IPOPT); :mod:`.combined`
chains a search and a polish (``optuna+ipopt``). They evaluate
designs with :mod:`swashlab.design.analysis` and are driven by :mod:`swashlab.design.study`.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "OPTIMISERS",
    "Budget",
    "IpoptResult",
    "Optimiser",
    "OptimiserResult",
    "Problem",
    "RobustEvaluator",
    "exchange_ipopt",
    "optimiser",
    "run_optuna",
    "solve_bandwidth",
    "solve_multi_model",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "OPTIMISERS": ".registry",
        "optimiser": ".registry",
        "Budget": ".base",
        "Optimiser": ".base",
        "OptimiserResult": ".base",
        "Problem": ".base",
        "IpoptResult": ".ipopt",
        "solve_bandwidth": ".ipopt",
        "solve_multi_model": ".ipopt",
        "run_optuna": ".search",
        "RobustEvaluator": ".robust",
        "exchange_ipopt": ".robust",
    },
)
