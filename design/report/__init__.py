"""Study reports: one folder with ``report.md``, ``report.html``, figures and ``summary.json``.

:func:`write_report` turns one or more study records (``result.json`` of ``swashlab study run``)
into a report of the first study, with the other records' best designs and Pareto fronts
overlaid. The claims of the thesis (section 4.4.3) are checked against the record's
thesis-strategy rows: every verdict is derived from the numbers.

One module per job: :mod:`.document` (blocks rendered to Markdown and HTML), :mod:`.reading`
(record values), :mod:`.designs` (the compared designs), :mod:`.figures`, the sections
(:mod:`.sections`, :mod:`.comparison`, :mod:`.robustness`, :mod:`.claims`), :mod:`.bode` (the
Bode overlay figure) and :mod:`.writer` (the folder, written atomically). It reads the records of
every stage before it and sits just before :mod:`swashlab.design.cli`.
"""

from swashlab.design.lazy import lazy_exports

__all__ = [
    "REPORT_FILES",
    "THESIS_CLAIMS",
    "thesis_claims",
    "write_report",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "THESIS_CLAIMS": ".claims",
        "thesis_claims": ".claims",
        "REPORT_FILES": ".writer",
        "write_report": ".writer",
    },
)
