"""Writing a report folder: the figures, ``report.md``, ``report.html`` and ``summary.json``.

The folder is written atomically: everything goes into a temporary folder next to ``out``,
which then replaces ``out``; if anything fails, ``out`` is left as it was.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

from swashlab.design.forking import Pending
from swashlab.design.records import write_json_atomic
from swashlab.design.report.calibration import calibration_section
from swashlab.design.report.claims import claims_section
from swashlab.design.report.comparison import metrics_section
from swashlab.design.report.designs import best_entries, thesis_strategy_entries
from swashlab.design.report.document import Doc
from swashlab.design.report.figures import (
    bode_figure,
    family_colours,
    history_figure,
    pareto_figure,
)
from swashlab.design.report.reading import normalise, record_name, record_study
from swashlab.design.report.robustness import robust_section
from swashlab.design.report.sections import (
    best_section,
    model_section,
    optimizer_section,
    provenance_section,
)
from swashlab.design.report.verification import FIGURE as VERIFICATION_FIGURE
from swashlab.design.report.verification import start_verification, verification_section
from swashlab.models.errors import BadInput, OutputExists

__all__ = ["REPORT_FILES", "write_report"]


REPORT_FILES = ("report.md", "report.html", "summary.json", "bode.png")
"""Files every report has; ``history.png`` and ``pareto.png`` only when there is data,
``verification.png`` when the best design was verified on the rig."""


def _build(records: list[dict], folder: Path) -> None:
    # the nonlinear verification (the report's longest part) runs on the other core meanwhile
    pending = start_verification(records, folder)
    try:
        _build_with(records, folder, pending)
    finally:
        if pending is not None:
            pending.cancel()


def _build_with(records: list[dict], folder: Path, pending: Pending | None) -> None:
    first = records[0]
    reference = next((r for r in records if r.get("thesis_strategies")), first)
    info = record_study(first).get("study", {})
    title = f"swashlab study report: {record_name(first)}"
    doc = Doc()
    doc.h(1, title)
    if info.get("description"):
        doc.p(" ".join(str(info["description"]).split()))
    try:
        version = metadata.version("swashlab")
    except metadata.PackageNotFoundError:
        version = "?"
    now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    doc.p(
        f"Records: {', '.join(record_name(r) for r in records)}. "
        f"Generated {now} with swashlab {version}."
    )

    strategy_entries = thesis_strategy_entries(reference)
    entries = best_entries(records) + strategy_entries
    colours = family_colours(records)  # one colour per record in every figure
    bode = bode_figure(entries, folder / "bode.png", colours)
    history = history_figure(records, folder / "history.png", colours)
    pareto, skipped, caveats = pareto_figure(
        records, strategy_entries, folder / "pareto.png", colours
    )

    best_section(doc, records)  # the answer first, then the evidence
    provenance_section(doc, records)
    model_section(doc, records)
    calibration = calibration_section(doc, records)  # default vs identified plant
    optimizer_section(doc, records, history)
    if pareto:
        doc.image(
            "pareto.png",
            "Objectives of every trial (light; o feasible, x infeasible), the Pareto fronts of "
            f"{', '.join(pareto)} (large markers, not joined: each point is its own design; "
            "coloured by the third objective when there is one) and the thesis strategies "
            "(open markers, labelled beside the axes).",
        )
        if caveats:
            doc.p("**Caveat:** " + "; ".join(caveats) + ".")
    if skipped:
        doc.p(
            f"Not in the Pareto plot (other objectives than {record_name(records[0])}'s first "
            f"two): {', '.join(skipped)}."
        )
    robust_section(doc, records)
    verification = verification_section(doc, records, folder, pending)
    table = metrics_section(doc, records, entries, reference, bode)
    claims = claims_section(doc, records, reference)

    (folder / "report.md").write_text(doc.markdown(), encoding="utf-8")
    (folder / "report.html").write_text(doc.html(title), encoding="utf-8")
    figures = (
        ["bode.png"] + (["history.png"] if history else []) + (["pareto.png"] if pareto else [])
    )
    if (folder / VERIFICATION_FIGURE).exists():
        figures.append(VERIFICATION_FIGURE)
    write_json_atomic(
        folder / "summary.json",
        {
            "title": title,
            "generated": now,
            "swashlab_version": version,
            "records": [record_name(r) for r in records],
            "strategy_source": record_name(reference)
            if reference.get("thesis_strategies")
            else None,
            "comparison": table,
            **claims,
            "figures": figures,
            "verification": verification,
            "calibration": calibration,
            "pareto_records": pareto,
            "pareto_skipped": skipped,
            "pareto_caveats": caveats,
        },
    )


def _remove_leftovers(out: Path) -> None:
    """Remove the temporary folders an interrupted report of ``out`` left (``kill -9`` skips
    the cleanup below), so that they do not pile up beside it."""
    for pattern in (f".{out.name}.*.tmp", f".{out.name}.*.old"):
        for leftover in out.parent.glob(pattern):
            if leftover.is_dir() and not leftover.is_symlink():
                shutil.rmtree(leftover, ignore_errors=True)


def _looks_like_report(path: Path) -> bool:
    return path.is_dir() and (not any(path.iterdir()) or (path / "report.md").exists())


def write_report(records: list[dict], out: Path) -> Path:
    """Write the report folder of ``records`` (the first is the subject) to ``out``, atomically.

    ``out`` may already hold an earlier report (it is replaced) but nothing else. Returns ``out``.
    """
    if not records:
        raise BadInput("write_report: no records")
    out = Path(out)
    if out.exists() and not _looks_like_report(out):
        raise OutputExists(f"{out}: exists and is not a report folder; not replacing it")
    records = [normalise(r) for r in records]
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        _build(records, tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        for f in tmp.iterdir():
            os.chmod(f, 0o666 & ~umask)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.replace(out, old / out.name)
            try:
                os.replace(tmp, out)
            except BaseException:
                os.replace(old / out.name, out)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out
