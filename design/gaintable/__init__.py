"""Gain tables: one study optimised at each operating point of a schedule, then used.

:mod:`.table` runs a schedule (resuming row by row), writes ``gain-table.json``, exports it as
CSV, JSON or MATLAB ``.mat`` with provenance, re-evaluates an imported table and interpolates a
design between its rows. It sits after :mod:`swashlab.design.study` (each row is a study run)
and before :mod:`swashlab.design.robustness` (a sweep may take a table row as its design).
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "EXPORT_FORMATS",
    "TABLE_FILE",
    "Schedule",
    "export_table",
    "interpolate",
    "load_schedule",
    "load_table",
    "reevaluate",
    "row_design",
    "run_schedule",
]

__getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(__all__, ".table"))
