"""A finished sweep's records: ``summary.json``/``summary.md``, table rows, reuse checks."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.records import write_json_atomic, write_text_atomic

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = [
    "SAMPLES_FILE",
    "SUMMARY_FILE",
    "SUMMARY_LABELS",
    "SUMMARY_METRICS",
    "format_value",
    "json_number",
    "load_summary",
    "matches",
    "plot_files",
    "summary_markdown",
    "summary_rows",
    "write_summary",
]

SAMPLES_FILE = "samples.parquet"
"""Every sample's parameters and metrics, one Parquet row group per chunk."""
SUMMARY_FILE = "summary.json"
"""The summary :func:`~.run.run_sweep` returns, beside its Markdown twin ``summary.md``."""
SUMMARY_METRICS = ("x_R.bandwidth_hz", "x_R.peak_db", "x_R.peak_hz", "phase_margin_deg")
"""The metrics whose 5th/50th/95th percentiles the summary reports (rotor output x_R)."""


def write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    """``summary.json`` and ``summary.md``, each written atomically."""
    write_json_atomic(out_dir / SUMMARY_FILE, summary)
    write_text_atomic(out_dir / "summary.md", summary_markdown(summary))


def load_summary(out_dir: Path) -> dict[str, Any] | None:
    """The stored ``summary.json`` of ``out_dir``, None if it is missing or unreadable."""
    path = out_dir / SUMMARY_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def format_value(value: Any, digits: int = 4) -> str:
    """A summary value for a table cell: ``digits`` significant digits, "-" for None, yes/no."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


SUMMARY_LABELS = {key: REGISTRY.label(key) for key in SUMMARY_METRICS}
_WORST_OF = {
    "x_R.bandwidth_hz": "min_bandwidth_hz",
    "x_R.peak_db": "max_peak_db",
    "phase_margin_deg": "min_phase_margin_deg",
}


def summary_rows(summary: Mapping[str, Any]) -> list[tuple[str, str, str, str, str, str]]:
    """(metric, nominal, p5, p50, p95, worst) rows of the summary table."""
    rows = []
    for key, label in SUMMARY_LABELS.items():
        p = summary["percentiles"][key]
        worst = summary["worst_case"].get(_WORST_OF.get(key, ""), {}).get("value")
        rows.append(
            (
                label,
                format_value(summary["nominal"].get(key)),
                format_value(json_number(p["p5"])),
                format_value(json_number(p["p50"])),
                format_value(json_number(p["p95"])),
                format_value(json_number(worst)) if key in _WORST_OF else "-",
            )
        )
    return rows


def json_number(value: Any) -> Any:
    """JSON's spelled-out non-finite numbers back to floats."""
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """``summary.md``: the run, ranges, percentile table, constraints, worst cases, plots."""
    s, d, y = summary["sweep"], summary["design"], summary["yield"]
    lines = [
        f"# Sweep {s['name']}",
        "",
        s["description"] or "",
        "",
        f"- design: {d['kind']} ({d['structure']}), from {d.get('study_file') or 'the sweep file'}"
        + (" — STALE: the study file changed since its result" if d.get("stale") else ""),
        f"- sampler: {s['sampler']}, seed {s['seed']}, {s['samples']} samples (+ the nominal "
        "sample 0)",
        f"- stable: {summary['stable_fraction']:.4%} ({summary['stable_count']} of {s['samples']})",
        f"- yield: {y['fraction']:.4%} ({y['count']}) against {y['constraints_from']}",
        "- usage limits: 1 cm pilot sine at "
        + (
            f"{y['usage_frequency_hz']:.4g} Hz on every sample"
            if y.get("usage_frequency_hz")
            else "each sample's own rotor bandwidth"
        ),
        "",
        "| parameter | low | high | nominal | unit |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, r in summary["ranges"].items():
        low, high, nominal = (format_value(r[k], 6) for k in ("low", "high", "nominal"))
        lines.append(f"| {name} | {low} | {high} | {nominal} | {r['unit']} |")
    lines += [
        "",
        "| metric | nominal | p5 | p50 | p95 | worst |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in summary_rows(summary)]
    if y["constraints"]:
        lines += ["", "| constraint | min | max | satisfied by |", "| --- | --- | --- | --- |"]
        for c in y["constraints"]:
            lines.append(
                f"| {c['constraint']} | {format_value(c['min'])} | {format_value(c['max'])} "
                f"| {c['fraction_satisfied']:.4%} |"
            )
    lines += ["", "Worst cases over the stable samples:", ""]
    for key, w in summary["worst_case"].items():
        params = ", ".join(f"{k} = {format_value(v, 6)}" for k, v in w["parameters"].items())
        value = format_value(json_number(w["value"]), 6)
        lines.append(f"- {key}: {value} at sample {w['sample']} ({params})")
    t = summary["timing"]
    lines += [
        "",
        f"{s['rows']} rows in {t['seconds']:.1f} s ({t['us_per_sample']:.1f} µs/sample; matrices "
        f"{t['matrices_seconds']:.1f} s, metrics {t['metrics_seconds']:.1f} s, writing "
        f"{t['write_seconds']:.1f} s), engine {summary['engine']['name']}"
        + (
            f"; {t['resumed_chunks']} of {t['chunks']} chunks from an interrupted run."
            if t.get("resumed_chunks")
            else "."
        ),
        "",
    ]
    for name in plot_files(summary):
        lines.append(f"![{name}]({name})")
    return "\n".join(lines).rstrip() + "\n"


def plot_files(summary: Mapping[str, Any]) -> list[str]:
    """The sweep's plot files, each once (a redrawn default heatmap has two keys, one file)."""
    return list(dict.fromkeys(summary["files"].get("plots", {}).values()))


def matches(sweep: Sweep, summary: Mapping[str, Any] | None, engine: str) -> bool:
    """Does a stored summary belong to this very sweep (same file bytes, samples, engine)?"""
    if not summary or not (sweep.results_dir / SAMPLES_FILE).exists():
        return False
    s = summary.get("sweep", {})
    return (
        sweep.file_hash is not None
        and s.get("file_sha256") == sweep.file_hash
        and s.get("samples") == sweep.row_count()
        and summary.get("engine", {}).get("name") == engine
    )
