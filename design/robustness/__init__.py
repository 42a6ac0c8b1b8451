"""Robustness of one design over ranges of plant parameters.

:mod:`.sweep` samples the parameter box (up to millions of plants, streamed to Parquet) and
summarises the spread of the metrics and the yield against the study's constraints;
:mod:`.certificate` proves stability over the whole box with a common quadratic Lyapunov
function (an SDP), checked by sampling. It sits after :mod:`swashlab.design.gaintable` (a sweep's
design may come from a study or a gain table) and before :mod:`swashlab.design.report`.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "Certificate",
    "Sweep",
    "certify",
    "load_sweep",
    "parse_range",
    "run_sweep",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Certificate": ".certificate",
        "certify": ".certificate",
        "parse_range": ".certificate",
        "Sweep": ".sweep",
        "load_sweep": ".sweep",
        "run_sweep": ".sweep",
    },
)
