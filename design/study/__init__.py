"""Studies: an experiment plan in a TOML file, run, re-checked exactly and recorded.

:mod:`.schema` reads and validates a study file (``docs/study-format.md``) with one-line errors
naming the file and field (:mod:`.validation` phrases them); :mod:`.run` optimises it with the
back ends of :mod:`swashlab.design.optimise`, re-evaluates every reported design with the exact
one-at-a-time evaluation and writes ``result.json`` with its provenance. It sits after
:mod:`swashlab.design.optimise` and before the gain tables, sweeps and reports built on studies.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "RESULT_FILE",
    "Study",
    "StudyContext",
    "StudyError",
    "load_result",
    "load_study",
    "resolve_limit",
    "run_study",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Study": ".schema",
        "load_study": ".schema",
        "StudyError": ".schema",
        "resolve_limit": ".schema",
        "RESULT_FILE": ".run",
        "StudyContext": ".run",
        "load_result": ".run",
        "run_study": ".run",
    },
)
