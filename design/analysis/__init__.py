"""Analysis: the metrics of a design, one at a time (the exact reference) or many at once.

:mod:`.metrics` (one linear system: bandwidth, peak, phase, step, margins, poles),
:mod:`.evaluation` (every metric of one :class:`~swashlab.design.loop.design.Design`, the exact
path), :mod:`.batch` and :mod:`.batch_metrics` (thousands of designs at once, to 1e-9 of the
exact path), :mod:`.modal` (the certified modal algorithm), :mod:`.stability` (the one stability
test and conditioning rule), :mod:`.registry` (every metric, declared once), :mod:`.compiled`
(compiled C for the batched matrices) and :mod:`.symbolic` (CasADi responses for IPOPT). It
sits after :mod:`swashlab.design.loop` and before the optimisers.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "REGISTRY",
    "BatchEvaluator",
    "ChannelMetrics",
    "Evaluation",
    "SymbolicDesign",
    "evaluate",
    "evaluate_strategies",
    "is_stable",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ChannelMetrics": ".evaluation",
        "Evaluation": ".evaluation",
        "evaluate": ".evaluation",
        "evaluate_strategies": ".evaluation",
        "BatchEvaluator": ".batch",
        "REGISTRY": ".registry",
        "is_stable": ".stability",
        "SymbolicDesign": ".symbolic",
    },
)
