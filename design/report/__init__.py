"""Study reports: one folder with ``report.md``, ``report.html``, figures and ``summary.json``.

:func:`write_report` turns one or more study records (``result.json`` of ``swashlab study run``)
into a report of the first study, with the other records' best designs and Pareto fronts
overlaid. The claims of the thesis (section 4.4.3) are checked against the record's
thesis-strategy rows: every verdict is derived from the numbers.

One module per job: :mod:`.document` (blocks rendered to Markdown and HTML), :mod:`.reading`
(record values), :mod:`.designs` (the compared designs), :mod:`.figures`, the sections
(:mod:`.sections`, :mod:`.comparison`, :mod:`.robustness`, :mod:`.claims`) and
:mod:`.writer` (the folder, written atomically).
"""

from swashlab.design.report.claims import THESIS_CLAIMS, thesis_claims
from swashlab.design.report.writer import REPORT_FILES, write_report

__all__ = [
    "REPORT_FILES",
    "THESIS_CLAIMS",
    "thesis_claims",
    "write_report",
]
