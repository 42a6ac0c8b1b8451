"""Study reports: one folder with ``report.md``, ``report.html``, figures and ``summary.json``.

:func:`write_report` turns one or more study records (``result.json`` of ``swashlab study run``)
into a report of the first study, with the other records' best designs and Pareto fronts
overlaid. The document is built once as a list of blocks and rendered to Markdown and to HTML,
so both carry the same text and tables. The claims of the thesis (section 4.4.3) are checked
against the record's thesis-strategy rows: every verdict is derived from the numbers.

The folder is written atomically: everything goes into a temporary folder next to ``out``,
which then replaces ``out``; if anything fails, ``out`` is left as it was.
"""

from __future__ import annotations

import contextlib
import copy
import datetime as _dt
import functools
import html
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from swashlab.design.cli.common import DESIGN_ALIASES
from swashlab.design.cli.output import to_jsonable
from swashlab.models import PlantParameters
from swashlab.models.parameters import parameter_info

from .controller import ControllerParameters, ControllerStructure, controller_parameter_info
from .evaluation import L_PER_MIN, Design, evaluate
from .optimize_optuna import UNSTABLE_PENALTY
from .plots import bode_overlay
from .strategies import Strategy, strategies
from .study import HARDWARE_LIMITS, METRICS
from .study_run import design_from_dict, write_json_atomic

__all__ = [
    "REPORT_FILES",
    "THESIS_CLAIMS",
    "thesis_claims",
    "write_report",
]

REPORT_FILES = ("report.md", "report.html", "summary.json", "bode.png")
"""Files every report has; ``history.png`` and ``pareto.png`` only when there is data."""

THESIS_CLAIMS = {
    "peak_from_hz": 2.5,  # thesis 4.4.3: the uncontrolled rotor resonance, "about 2.5 Hz"
    "peak_to_hz": 6.0,  # ... lifted by the f2/f1 strategies to "about 6 Hz"
    "about": 0.10,  # "about" read as within 10 %: a lift to >= 5.4 Hz reproduces the claim
    "range_beyond_hz": 15.0,  # ... and the -3 dB range widened beyond 15 Hz
}
"""What the thesis (section 4.4.3) claims for the f2/f1 strategies, and the tolerance used."""

_OUTPUTS = ("x_p", "x_R")
_STRATEGY_FIELDS = {  # thesis-strategy row key -> key of the flat metrics
    "bandwidth_hz": "{out}.bandwidth_hz",
    "upper_bandwidth_hz": "{out}.upper_bandwidth_hz",
    "peak_db": "{out}.peak_db",
    "peak_hz": "{out}.peak_hz",
    "cylinder_bandwidth_hz": "x_p.bandwidth_hz",
    "phase_margin_deg": "phase_margin_deg",
}
_KIND_TEXT = {
    "1mass": "1-mass FCA (piston and lumped load)",
    "2mass": "2-mass (piston, rotor)",
    "3mass": "3-mass (piston, swashplate, blades)",
}
_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:80rem;margin:2rem auto;
padding:0 1rem;line-height:1.45;color:#1d1d1f;background:#fff}
h1{border-bottom:2px solid #355c7d;padding-bottom:.3rem}h2{margin-top:2.2rem;color:#355c7d;
border-bottom:1px solid #ddd}h3{margin-top:1.4rem}
.wrap{overflow-x:auto}table{border-collapse:collapse;margin:.6rem 0 1rem;font-size:.86rem}
th,td{border:1px solid #c8c8c8;padding:.22rem .5rem;text-align:left;vertical-align:top}
th{background:#eef2f6}tr:nth-child(even) td{background:#fafafa}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
img{max-width:100%;border:1px solid #ddd;margin:.4rem 0}figcaption{font-size:.85rem;color:#555}
code{background:#f3f3f3;padding:0 .2rem;border-radius:3px}
li{margin:.25rem 0}strong{color:#102a43}
""".strip()


# --------------------------------------------------------------------------------------------
# the document: blocks rendered to Markdown and HTML
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Heading:
    level: int
    text: str


@dataclass(frozen=True)
class _Para:
    text: str


@dataclass(frozen=True)
class _List:
    items: tuple[str, ...]


@dataclass(frozen=True)
class _Table:
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class _Image:
    file: str
    caption: str


_Block = _Heading | _Para | _List | _Table | _Image


class _Doc:
    def __init__(self) -> None:
        self.blocks: list[_Block] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(_Heading(level, text))

    def p(self, text: str) -> None:
        self.blocks.append(_Para(text))

    def ul(self, items: Sequence[str]) -> None:
        if items:
            self.blocks.append(_List(tuple(items)))

    def table(self, headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        self.blocks.append(
            _Table(tuple(map(str, headers)), tuple(tuple(map(str, r)) for r in rows))
        )

    def image(self, file: str, caption: str) -> None:
        self.blocks.append(_Image(file, caption))

    def markdown(self) -> str:
        out: list[str] = []
        for b in self.blocks:
            if isinstance(b, _Heading):
                out.append(f"{'#' * b.level} {b.text}")
            elif isinstance(b, _Para):
                out.append(b.text)
            elif isinstance(b, _List):
                out.append("\n".join(f"- {item}" for item in b.items))
            elif isinstance(b, _Table):
                lines = [_md_row(b.headers), "|" + "|".join("---" for _ in b.headers) + "|"]
                lines += [_md_row(r) for r in b.rows]
                out.append("\n".join(lines))
            else:
                out.append(f"![{b.caption}]({b.file})\n\n*{b.caption}*")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        body: list[str] = []
        for b in self.blocks:
            if isinstance(b, _Heading):
                body.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
            elif isinstance(b, _Para):
                body.append(f"<p>{_inline(b.text)}</p>")
            elif isinstance(b, _List):
                items = "".join(f"<li>{_inline(item)}</li>" for item in b.items)
                body.append(f"<ul>{items}</ul>")
            elif isinstance(b, _Table):
                head = "".join(f"<th>{html.escape(h)}</th>" for h in b.headers)
                rows = "".join(
                    "<tr>" + "".join(_html_cell(c) for c in r) + "</tr>\n" for r in b.rows
                )
                body.append(
                    f'<div class="wrap"><table>\n<thead><tr>{head}</tr></thead>\n'
                    f"<tbody>\n{rows}</tbody></table></div>"
                )
            else:
                alt = html.escape(b.caption, quote=True)
                body.append(
                    f'<figure><img src="{html.escape(b.file, quote=True)}" alt="{alt}">'
                    f"<figcaption>{_inline(b.caption)}</figcaption></figure>"
                )
        return (
            '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{html.escape(title)}</title>\n<style>\n{_CSS}\n</style>\n</head>\n<body>\n"
            + "\n".join(body)
            + "\n</body>\n</html>\n"
        )


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |"


def _inline(text: str) -> str:
    """Escaped text with ``**bold**`` and ```code``` spans as HTML."""
    out = html.escape(text, quote=False)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", out)


_NUMERIC = re.compile(r"^[-+−]?(\d|∞|n/a$)")


def _html_cell(text: str) -> str:
    cls = ' class="num"' if _NUMERIC.match(text) else ""
    return f"<td{cls}>{html.escape(text, quote=False)}</td>"


# --------------------------------------------------------------------------------------------
# reading records
# --------------------------------------------------------------------------------------------


def _num(value: Any) -> float | None:
    """A record number as a float (the JSON strings "inf"/"nan" included); None when absent."""
    if value is None or isinstance(value, bool):
        return None if value is None else float(value)
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def _finite(value: Any) -> float | None:
    x = _num(value)
    return x if x is not None and math.isfinite(x) else None


def _fmt(value: Any, spec: str = ".4g", scale: float = 1.0) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    x = _num(value)
    if x is None:
        return "–"
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return format(x * scale, spec)


def _yes(value: Any) -> str:
    return "–" if value is None else ("yes" if value else "no")


def _normalise(record: dict) -> dict:
    """A plain-JSON deep copy (numpy values and non-finite floats as in ``result.json``)."""
    return json.loads(json.dumps(to_jsonable(copy.deepcopy(record))))


def _name(record: dict) -> str:
    prov = record.get("provenance") or {}
    return str(prov.get("study_name") or record.get("study", {}).get("study", {}).get("name", "?"))


def _study(record: dict) -> dict:
    return record.get("study") or {}


def _method(record: dict) -> str:
    return str(_study(record).get("optimizer", {}).get("method", "?"))


def _unit(metric: str) -> str:
    info = METRICS.get(metric)
    return "" if info is None or info.unit == "-" else info.unit


def _metric_of(label: str) -> str:
    return label.split("(", 1)[0]


def _parameter_units() -> dict[str, str]:
    units = {p.name: p.unit for p in parameter_info()}
    units.update({c["name"]: c["unit"] for c in controller_parameter_info()})
    return units


def _rotor_output(record: dict) -> str:
    return "x_p" if record.get("model") == "1mass" else "x_R"


def _flat_metrics(ev: dict | None) -> dict[str, float | bool | None]:
    """The key metrics of an evaluation dict (``Evaluation.to_dict``) as one flat mapping."""
    out: dict[str, float | bool | None] = {"stable": bool(ev and ev.get("stable"))}
    ev = ev or {}
    channels = ev.get("channels") or {}
    for o in _OUTPUTS:
        ch = channels.get(o) or {}
        for key in (
            "bandwidth_hz",
            "upper_bandwidth_hz",
            "peak_db",
            "peak_hz",
            "phase_deg",
            "phase_frequency_hz",
            "rise_time_s",
            "settling_time_s",
            "overshoot_pct",
        ):
            out[f"{o}.{key}"] = _num(ch.get(key))
    margins = ev.get("margins") or {}
    out["phase_margin_deg"] = _num(margins.get("phase_margin_deg"))
    out["gain_margin_db"] = _num(margins.get("gain_margin_db"))
    for test in ("sine", "step"):
        usage = ev.get(f"{test}_usage") or {}
        peaks = usage.get("peaks") or {}
        flow = _num(peaks.get("Q_L"))
        out[f"{test}.frequency_hz"] = _num(usage.get("frequency_hz"))
        out[f"{test}.spool_opening_m"] = _num(peaks.get("x_v"))
        out[f"{test}.flow_l_per_min"] = None if flow is None else flow * L_PER_MIN
        out[f"{test}.piston_travel_m"] = _num(peaks.get("x_p"))
        out[f"{test}.sca_travel_m"] = _num(peaks.get("x_SCA"))
    return out


# --------------------------------------------------------------------------------------------
# the thesis's claims
# --------------------------------------------------------------------------------------------


def _strategy_label(row: dict) -> str:
    return f"{row['strategy']}, f2/f1 = {_fmt(row.get('f2_f1'), 'g')}, SCA {row.get('sca')}"


def _uncontrolled_index(rows: Sequence[dict]) -> int:
    for i, row in enumerate(rows):
        if _num(row.get("f2_f1")) == 0.0 and row.get("sca") == "none":
            return i
    return 0


def thesis_claims(rows: Sequence[dict]) -> dict[str, Any]:
    """Check the thesis's section-4.4.3 claims against thesis-strategy rows (rotor output).

    Returns the numbers and a verdict per claim (True = reproduced, False = not reproduced,
    None = can't be checked): ``resonance_lifted`` (a stable strategy's rotor peak at about
    6 Hz or higher), ``lower_peak`` (a stable strategy with a lower rotor peak than the
    uncontrolled FCA) and ``range_beyond_15hz`` (a stable strategy whose −3 dB range reaches
    beyond 15 Hz). The uncontrolled FCA is the row with f2/f1 = 0 and no SCA.
    """
    rows = list(rows)
    if not rows:
        return {
            "strategies": 0,
            "verdicts": dict.fromkeys(("resonance_lifted", "lower_peak", "range_beyond_15hz")),
        }
    base_i = _uncontrolled_index(rows)
    base = rows[base_i]
    others = [r for i, r in enumerate(rows) if i != base_i]
    stable = [r for r in others if r.get("stable") and _num(r.get("peak_hz")) is not None]
    unstable = [r for r in rows if not r.get("stable")]

    def pick(key: str, best: Any) -> dict | None:
        values = [r for r in stable if _finite(r.get(key)) is not None]
        return best(values, key=lambda r: _finite(r[key])) if values else None

    def brief(row: dict | None) -> dict | None:
        if row is None:
            return None
        return {
            "strategy": row["strategy"],
            "sca": row.get("sca"),
            "f2_f1": _num(row["f2_f1"]),
            "label": _strategy_label(row),
            "peak_hz": _num(row.get("peak_hz")),
            "peak_db": _num(row.get("peak_db")),
            "bandwidth_hz": _num(row.get("bandwidth_hz")),
            "upper_bandwidth_hz": _num(row.get("upper_bandwidth_hz")),
            "within_physical_limits": row.get("within_physical_limits"),
        }

    highest, lowest, widest = (
        pick("peak_hz", max),
        pick("peak_db", min),
        pick("upper_bandwidth_hz", max),
    )
    base_ok = bool(base.get("stable")) and _num(base.get("peak_db")) is not None
    base_peak = _num(base.get("peak_db")) if base_ok else None
    lower = [
        r
        for r in stable
        if base_peak is not None
        and _num(r.get("peak_db")) is not None
        and _num(r["peak_db"]) < base_peak
    ]
    threshold = THESIS_CLAIMS["peak_to_hz"] * (1.0 - THESIS_CLAIMS["about"])
    peak_from = THESIS_CLAIMS["peak_from_hz"]
    base_hz = _num(base.get("peak_hz")) if base_ok else None
    return {
        "thesis": dict(THESIS_CLAIMS),
        "lift_threshold_hz": threshold,
        "strategies": len(rows),
        "stable": len(rows) - len(unstable),
        "stable_strategies": len(stable),
        "uncontrolled": brief(base),
        "uncontrolled_peak_near_thesis": None
        if base_hz is None
        else bool(abs(base_hz - peak_from) <= THESIS_CLAIMS["about"] * peak_from),
        "unstable": [_strategy_label(r) for r in unstable],
        "highest_peak": brief(highest),
        "lowest_peak": brief(lowest),
        "lower_peak_than_uncontrolled": [brief(r) for r in lower],
        "largest_range": brief(widest),
        "verdicts": {
            "resonance_lifted": None
            if highest is None
            else bool(_num(highest["peak_hz"]) >= threshold),
            "lower_peak": None if base_peak is None or not stable else bool(lower),
            "range_beyond_15hz": None
            if widest is None
            else bool(_num(widest["upper_bandwidth_hz"]) > THESIS_CLAIMS["range_beyond_hz"]),
        },
    }


def _dominance(record: dict) -> dict[str, Any] | None:
    """How many thesis strategies the record's best design dominates (``dominated_by_best``)."""
    rows = record.get("thesis_strategies") or []
    compared = [r for r in rows if "dominated_by_best" in r]
    if not compared:
        return None
    out = _rotor_output(record)
    ch = (record.get("best") or {}).get("evaluation", {}).get("channels", {}).get(out, {})
    stable = [r for r in rows if r.get("stable")]
    within = [r for r in stable if r.get("within_physical_limits")]
    missing = [r for r in stable if "dominated_by_best" not in r]
    return {
        "record": _name(record),
        "output": out,
        "best_bandwidth_hz": _num(ch.get("bandwidth_hz")),
        "best_peak_db": _num(ch.get("peak_db")),
        "rows": len(rows),
        "stable_rows": len(stable),
        "unstable_rows": len(rows) - len(stable),
        "dominated": sum(bool(r.get("dominated_by_best")) for r in stable),
        "within_limits_rows": len(within),
        "dominated_within_limits": sum(bool(r.get("dominated_by_best")) for r in within),
        "not_dominated": [_strategy_label(r) for r in stable if not r.get("dominated_by_best")],
        "dominates_all": bool(stable)
        and not missing
        and all(r.get("dominated_by_best") for r in stable),
        "dominates_all_within_limits": None
        if not within
        else all(bool(r.get("dominated_by_best")) for r in within),
    }


# --------------------------------------------------------------------------------------------
# the comparison designs
# --------------------------------------------------------------------------------------------


@dataclass
class _Entry:
    """One design of the comparison table."""

    label: str
    kind: str  # "best" | "uncontrolled" | "strategy"
    record: str
    metrics: dict[str, float | bool | None]
    row: dict | None = None
    strategy: Strategy | None = None
    design: Design | None = None
    short: str = ""  # the Bode legend's label


def _strategy_entries(record: dict) -> list[_Entry]:
    """The thesis strategies of ``record`` (or the uncontrolled FCA alone when it has none).

    The numbers stored in the record's rows are used as they are; the metrics a row doesn't
    store (phase at 10 Hz, step response, gain margin, usage) are re-evaluated from the record's
    parameters with the installed swashlab.
    """
    kind, params = record["model"], PlantParameters(**record["parameters"])
    items = strategies(kind, params)
    rows = record.get("thesis_strategies") or []
    out = []
    for i, s in enumerate(items):
        row = next((r for r in rows if r["strategy"] == s.name and r.get("sca") == s.sca), None)
        if rows and row is None:
            continue
        if not rows and i > 0:
            break  # no strategies in the record: the uncontrolled FCA only
        m = _flat_metrics(_evaluated(s.design))
        if row is not None:
            m["stable"] = bool(row.get("stable"))
            for key, target in _STRATEGY_FIELDS.items():
                value = _num(row.get(key))
                if value is not None:
                    m[target.format(out=_rotor_output(record))] = value
        baseline = s.f2_f1 == 0.0 and s.sca == "none"
        label = (
            "uncontrolled FCA (no control, f2/f1 = 0, no SCA)"
            if baseline
            else _strategy_label(row or {"strategy": s.name, "f2_f1": s.f2_f1, "sca": s.sca})
        )
        short = "uncontrolled FCA" if baseline else f"f2/f1 = {s.f2_f1:g}, SCA {s.sca}"
        out.append(
            _Entry(
                label,
                "uncontrolled" if baseline else "strategy",
                _name(record),
                m,
                row,
                s,
                s.design,
                short,
            )
        )
    out.sort(key=lambda e: e.kind != "uncontrolled")
    return out


@functools.lru_cache(maxsize=64)
def _evaluated(design: Design) -> dict:
    """``evaluate(design)`` as plain JSON (cached: strategies recur across reports)."""
    return _normalise(evaluate(design).to_dict())


def _best_entries(records: Sequence[dict]) -> list[_Entry]:
    out = []
    for r in records:
        best = r.get("best")
        if not best:
            continue
        out.append(
            _Entry(
                f"best: {_name(r)} ({best.get('source', '?')})",
                "best",
                _name(r),
                _flat_metrics(best.get("evaluation")),
                None,
                None,
                _best_design(r),
                f"best: {_name(r)}",
            )
        )
    return out


def _best_design(record: dict) -> Design:
    """The best design, from ``best.design`` or (older records) the record's parts."""
    best = record["best"]
    if best.get("design"):
        return design_from_dict(best["design"])
    values = best.get("variables") or {}
    plant = {k: v for k, v in values.items() if k in PlantParameters.names()}
    controller = {k: v for k, v in values.items() if k not in plant}
    return Design(
        record["model"],
        PlantParameters(**{**record["parameters"], **plant}),
        ControllerStructure(**_study(record).get("structure", {})),
        ControllerParameters(**{**record["controller"], **controller}),
    )


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextlib.contextmanager
def _many_colours() -> Iterator[None]:
    """A 20-colour cycle, so a dozen overlaid curves stay distinguishable."""
    import matplotlib
    from cycler import cycler

    plt = _pyplot()
    colours = [
        plt.get_cmap("tab20")(i)
        for i in (0, 6, 2, 4, 8, 10, 12, 14, 16, 18, 1, 7, 3, 5, 9, 11, 13, 15, 17, 19)
    ]
    with matplotlib.rc_context({"axes.prop_cycle": cycler(color=colours)}):
        yield


def _bode_figure(entries: Sequence[_Entry], path: Path) -> list[str]:
    """x_i -> x_p and x_R of the stable designs; returns the labels plotted."""
    curves: list[tuple[str, Any]] = []
    seen: dict[Design, int] = {}
    for e in entries:
        if e.design is None or not e.metrics.get("stable"):
            continue
        label = e.short or e.label
        if e.design in seen:  # e.g. a fixed-design study's best is the uncontrolled FCA
            i = seen[e.design]
            curves[i] = (f"{curves[i][0]} = {label}", curves[i][1])
            continue
        seen[e.design] = len(curves)
        curves.append((label, e.design.state_space()))
    outputs = (
        ("x_p",)
        if entries and entries[0].design is not None and entries[0].design.kind == "1mass"
        else _OUTPUTS
    )
    with _many_colours():
        bode_overlay(curves, outputs, path, title="Closed loop x_i → output (stable designs)")
    return [label for label, _ in curves]


def _history_figure(records: Sequence[dict], path: Path) -> list[str]:
    """Best feasible objective vs trial (single-objective Optuna); [] and no file if none."""
    series: dict[str, list[tuple[str, list[int], list[float], float | None]]] = {}
    for r in records:
        optuna = (r.get("optimizer_status") or {}).get("optuna") or {}
        history = optuna.get("history") or []
        points = [(int(n), _num(v)) for n, v in history if _num(v) is not None]
        if not points:
            continue
        (objective,) = _study(r).get("objectives", [{}])[:1] or [{}]
        label = f"{objective.get('metric', 'objective')}({objective.get('output', '')})"
        best = r.get("best") or {}
        final = _num((best.get("objectives") or {}).get(label)) if best.get("feasible") else None
        series.setdefault(label, []).append(
            (_name(r), [p[0] for p in points], [p[1] for p in points], final)
        )
    if not series:
        return []
    plt = _pyplot()
    fig, axes = plt.subplots(len(series), 1, figsize=(8.0, 3.6 * len(series)), squeeze=False)
    names = []
    try:
        for ax, (label, items) in zip(axes[:, 0], series.items(), strict=True):
            for k, (name, x, y, final) in enumerate(items):
                colour = f"C{k % 10}"
                ax.step(x, y, where="post", color=colour, label=f"{name}: best feasible trial")
                if final is not None:
                    ax.axhline(
                        final,
                        color=colour,
                        ls="--",
                        lw=0.9,
                        label=f"{name}: reported best (exact) {final:.4g}",
                    )
                names.append(name)
            ax.set_xlabel("trial number")
            unit = _unit(_metric_of(label))
            ax.set_ylabel(f"{label} [{unit}]" if unit else label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle("Optuna: best feasible objective so far")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return names


def _objective_value(entry: _Entry, metric: str, output: str) -> float | None:
    value = entry.metrics.get(f"{output}.{metric}")
    return None if isinstance(value, bool) else value


def _pareto_figure(
    records: Sequence[dict], strategy_entries: Sequence[_Entry], path: Path
) -> tuple[list[str], list[str]]:
    """All trials and Pareto fronts of the multi-objective records on one pair of axes.

    Returns (records plotted, records left out because their first two objectives differ).
    """
    multi = [
        r for r in records if "pareto" in ((r.get("optimizer_status") or {}).get("optuna") or {})
    ]
    if not multi:
        return [], []
    axes_objectives = _study(multi[0]).get("objectives", [])[:2]
    if len(axes_objectives) < 2:
        return [], []
    keys = [(o["metric"], o["output"]) for o in axes_objectives]
    directions = [o["direction"] for o in axes_objectives]
    plotted, skipped = [], []
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 6.0))
    try:
        for k, r in enumerate(multi):
            objectives = _study(r).get("objectives", [])[:2]
            if [(o["metric"], o["output"]) for o in objectives] != keys:
                skipped.append(_name(r))
                continue
            colour, name = f"C{k % 10}", _name(r)
            optuna = r["optimizer_status"]["optuna"]
            worst = [0.0 if d == "maximize" else UNSTABLE_PENALTY for d in directions]
            shown: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
            dropped = 0
            for t in optuna.get("all_trials", []):
                xy = [_num(v) for v in t["objectives"][:2]]
                if any(v is None or not math.isfinite(v) for v in xy) or any(
                    v == w for v, w in zip(xy, worst, strict=True)
                ):
                    dropped += 1  # unstable trials carry the penalty values
                    continue
                shown[bool(t.get("feasible"))].append((xy[0], xy[1]))
            for feasible, marker in ((True, "o"), (False, "x")):
                pts = shown[feasible]
                if pts:
                    ax.scatter(
                        [p[0] for p in pts],
                        [p[1] for p in pts],
                        s=12,
                        marker=marker,
                        color=colour,
                        alpha=0.25,
                        linewidths=0.8,
                        label=f"{name}: {'feasible' if feasible else 'infeasible'} "
                        f"trials ({len(pts)})",
                    )
            front = sorted(
                (_num(p["objectives"][0]), _num(p["objectives"][1]))
                for p in optuna.get("pareto", [])
            )
            front = [p for p in front if None not in p]
            if front:
                ax.plot(
                    [p[0] for p in front],
                    [p[1] for p in front],
                    "-o",
                    color=colour,
                    ms=4,
                    lw=1.6,
                    label=f"{name}: Pareto front ({len(front)})",
                )
            if dropped:
                ax.plot([], [], " ", label=f"{name}: {dropped} unstable trials not shown")
            plotted.append(name)
        markers = {"none": "s", "P": "^", "PI": "D", "PID": "v"}
        for sca, marker in markers.items():
            pts = []
            for e in strategy_entries:
                if e.strategy is None or e.strategy.sca != sca or not e.metrics.get("stable"):
                    continue
                xy = [_objective_value(e, m, o) for m, o in keys]
                if None not in xy:
                    pts.append((e, xy))
            if not pts:
                continue
            ax.scatter(
                [p[1][0] for p in pts],
                [p[1][1] for p in pts],
                marker=marker,
                s=46,
                facecolors="none",
                edgecolors="k",
                linewidths=1.1,
                label=f"thesis strategies, SCA {sca}",
            )
            for e, (x, y) in pts:
                ratio = (
                    "uncontrolled" if e.kind == "uncontrolled" else f"f2/f1={e.strategy.f2_f1:g}"
                )
                ax.annotate(ratio, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
        for i, (metric, output) in enumerate(keys):
            unit = _unit(metric)
            text = f"{metric}({output})" + (f" [{unit}]" if unit else "") + f", {directions[i]}"
            (ax.set_xlabel if i == 0 else ax.set_ylabel)(text)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax.set_title("Objectives of all trials, the Pareto fronts and the thesis strategies")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return plotted, skipped


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------


def _provenance_section(doc: _Doc, records: Sequence[dict]) -> None:
    doc.h(2, "Provenance")
    names = [_name(r) for r in records]
    provs = [r.get("provenance") or {} for r in records]
    libraries = sorted({k for p in provs for k in (p.get("versions") or {}) if k != "swashlab"})

    def budget(r: dict) -> str:
        opt, quick = _study(r).get("optimizer", {}), bool((r.get("provenance") or {}).get("quick"))
        method = opt.get("method", "?")
        parts = []
        if method.startswith("optuna"):
            trials = opt.get("trials", "?")
            trials = min(opt.get("quick_trials", trials), trials) if quick else trials
            parts.append(f"{trials} trials")
        if "ipopt" in method:
            starts = opt.get("starts", "?")
            starts = min(opt.get("quick_starts", starts), starts) if quick else starts
            parts.append(f"{starts} starts")
        label = "quick (--quick)" if quick else "full"
        return f"{label}: {', '.join(parts)}" if parts else label

    rows = [
        ["swashlab version", *[p.get("swashlab_version", "?") for p in provs]],
        ["Python", *[p.get("python", "?") for p in provs]],
        *[[lib, *[(p.get("versions") or {}).get(lib, "–") for p in provs]] for lib in libraries],
        ["study file", *[p.get("study_file", "–") for p in provs]],
        [
            "study file sha256",
            *[p.get("study_file_sha256") or "– (built from a dict)" for p in provs],
        ],
        ["seed", *[str(p.get("seed", "?")) for p in provs]],
        ["date (UTC)", *[p.get("created", "?") for p in provs]],
        ["budget", *[budget(r) for r in records]],
        ["run time [s]", *[_fmt(r.get("seconds"), ".1f") for r in records]],
    ]
    doc.table(["", *names], rows)


def _model_section(doc: _Doc, records: Sequence[dict]) -> None:
    doc.h(2, "Model and structure")
    rows = []
    for r in records:
        s = _study(r)
        structure = s.get("structure", {})
        blocks = [
            f"SCA {structure.get('sca', 'none')}",
            f"feedback actuator {structure.get('feedback_actuator', 'none')}",
        ]
        blocks += [
            k.replace("_", " ")
            for k in (
                "stability_input",
                "rotor_velocity_feedback",
                "pressure_feedback",
                "prefilter",
            )
            if structure.get(k)
        ]
        overrides = s.get("model", {}).get("parameters") or {}
        fixed = s.get("controller") or {}
        rows.append(
            [
                _name(r),
                _KIND_TEXT.get(r.get("model", ""), str(r.get("model"))),
                r.get("structure", "?"),
                ", ".join(blocks),
                ", ".join(f"{k} = {_fmt(v, 'g')}" for k, v in overrides.items())
                or "none (thesis())",
                ", ".join(f"{k} = {_fmt(v, 'g')}" for k, v in fixed.items()) or "defaults",
            ]
        )
    doc.table(
        [
            "study",
            "model",
            "structure key",
            "control blocks",
            "plant overrides",
            "fixed controller values",
        ],
        rows,
    )


def _optimizer_section(doc: _Doc, records: Sequence[dict], history: list[str]) -> None:
    doc.h(2, "Optimiser status")
    for r in records:
        status = r.get("optimizer_status") or {}
        doc.h(3, f"{_name(r)}: {_method(r)}")
        if _method(r) == "none":
            doc.p(
                'No optimisation (`method = "none"`): the design at the variables\' starts '
                "(or the study's fixed design) was evaluated."
            )
        optuna = status.get("optuna")
        if optuna:
            doc.table(
                ["method", "trials complete", "feasible", "failed", "time [s]", "storage"],
                [
                    [
                        optuna.get("method", "?"),
                        optuna.get("trials_complete", "?"),
                        optuna.get("trials_feasible", "?"),
                        optuna.get("trials_failed", "?"),
                        _fmt(optuna.get("seconds"), ".1f"),
                        optuna.get("storage", "–"),
                    ]
                ],
            )
            if optuna.get("trials_feasible") == 0:
                doc.p(
                    "**No Optuna trial was feasible**: the least-violating trials were passed "
                    "on, and the reported best is checked exactly below."
                )
            if "pareto" in optuna:
                front = optuna["pareto"]
                feasible = sum(bool(p.get("feasible")) for p in front)
                doc.p(
                    f"Pareto front: {len(front)} designs ({feasible} feasible) from "
                    f"{len(optuna.get('all_trials', []))} complete trials."
                )
        best_before = status.get("optuna_best")
        if best_before:
            objs = ", ".join(f"{k} = {_fmt(v)}" for k, v in best_before["objectives"].items())
            doc.p(
                f"Optuna's best before IPOPT polishing: {objs} "
                f"({'feasible' if best_before.get('feasible') else 'infeasible'})."
            )
        ipopt = status.get("ipopt")
        if ipopt:
            starts = ipopt.get("starts", [])
            failed = [s for s in starts if not s.get("success")]
            doc.p(
                f"IPOPT: {len(starts)} starts, {len(failed)} failed; problem built in "
                f"{_fmt(ipopt.get('build_seconds'), '.2f')} s."
            )
            doc.table(
                [
                    "start",
                    "status",
                    "success",
                    "iterations",
                    "time [s]",
                    "bandwidth [Hz]",
                    "reason",
                    "reported best",
                ],
                [
                    [
                        i + 1,
                        s.get("status", "?"),
                        _yes(s.get("success")),
                        s.get("iterations", "?"),
                        _fmt(s.get("seconds"), ".2f"),
                        _fmt(s.get("bandwidth_hz")),
                        s.get("reason") or "–",
                        _yes(_same_design(s.get("design"), (r.get("best") or {}).get("variables"))),
                    ]
                    for i, s in enumerate(starts)
                ],
            )
    if history:
        doc.image(
            "history.png",
            "Best feasible objective vs trial number (Optuna, single "
            f"objective): {', '.join(history)}.",
        )


def _same_design(a: dict | None, b: dict | None) -> bool:
    """Whether two variable mappings are the same design (to ~1e-9 relative)."""
    if not a or not b or set(a) != set(b):
        return False
    return all(
        math.isclose(_num(a[k]) or 0.0, _num(b[k]) or 0.0, rel_tol=1e-9, abs_tol=1e-15) for k in a
    )


def _best_section(doc: _Doc, records: Sequence[dict]) -> None:
    doc.h(2, "Best design")
    units = _parameter_units()
    for r in records:
        best = r.get("best")
        doc.h(3, _name(r))
        if not best:
            doc.p("No design was reported (nothing to re-evaluate).")
            continue
        verdict = "**feasible**" if best.get("feasible") else "**infeasible**"
        doc.p(
            f"Source: {best.get('source', '?')}; {verdict} (re-evaluated exactly, every "
            "constraint checked)."
        )
        s = _study(r)
        declared = {DESIGN_ALIASES.get(v["name"], v["name"]): v for v in s.get("variables", [])}
        if best.get("variables"):
            rows = []
            for name, value in best["variables"].items():
                v = declared.get(name, {})
                written = v.get("name", name)
                label = written if written == name else f"{written} ({name})"
                bounds = (
                    (
                        f"{_fmt(v['low'], 'g')} … {_fmt(v['high'], 'g')}"
                        + (" (log)" if v.get("log") else "")
                    )
                    if v
                    else "–"
                )
                rows.append([label, _fmt(value, ".5g"), units.get(name, "") or "–", bounds])
            doc.table(["variable", "value", "unit", "bounds"], rows)
        else:
            doc.p("No design variables.")
        objectives = {f"{o['metric']}({o['output']})": o for o in s.get("objectives", [])}
        if best.get("objectives"):
            doc.table(
                ["objective", "direction", "value", "unit"],
                [
                    [
                        k,
                        objectives.get(k, {}).get("direction", "?"),
                        _fmt(v),
                        _unit(_metric_of(k)) or "–",
                    ]
                    for k, v in best["objectives"].items()
                ],
            )
        written = s.get("constraints", [])
        rows = []
        for i, c in enumerate(best.get("constraints") or []):
            metric = _metric_of(c["constraint"])
            unit = _unit(metric)
            named = written[i].get("max") if i < len(written) else None
            low, high = _num(c.get("min")), _num(c.get("max"))
            if metric == "stable":
                limit = "must be stable"
            elif low is not None and high is not None:
                limit = f"{_fmt(low)} … {_fmt(high)}"
            elif low is not None:
                limit = f"≥ {_fmt(low)}"
            else:
                limit = f"≤ {_fmt(high)}"
            if isinstance(named, str):
                limit += f" ({named})"
            value = (
                ("yes" if _num(c.get("value")) == 1.0 else "no")
                if metric == "stable"
                else _fmt(c.get("value"))
            )
            rows.append(
                [
                    c["constraint"],
                    value,
                    limit,
                    unit or "–",
                    "yes" if c.get("satisfied") else "**NO**",
                ]
            )
        if rows:
            doc.table(["constraint", "value", "limit", "unit", "satisfied"], rows)


def _metrics_section(
    doc: _Doc, records: Sequence[dict], entries: Sequence[_Entry], reference: dict, bode: list[str]
) -> list[dict]:
    doc.h(2, "Key metrics: the best design beside the thesis strategies")
    compared = [
        r
        for r in records
        if any("dominated_by_best" in row for row in r.get("thesis_strategies") or [])
    ]
    has_rows = bool(reference.get("thesis_strategies"))
    source = (
        f"Strategy rows are from the record of {_name(reference)}"
        if has_rows
        else "No record compares the thesis strategies; the uncontrolled FCA is evaluated "
        f"from the parameters of {_name(reference)}"
    )
    doc.p(
        f"{source}. Transfer functions are pilot input x_i → output of the closed loop, "
        "magnitudes relative to DC. Bandwidth: the first −3 dB crossing; −3 dB range: the "
        "frequency above which |G| stays below −3 dB. Usage: peaks for a 1 cm pilot sine "
        "at the rotor output's bandwidth and a 1 cm pilot step (linear model)."
    )
    if has_rows:
        doc.p(
            "Numbers stored in the record's strategy rows are used as they are; the others "
            "(phase at 10 Hz, step response, gain margin, usage) are re-evaluated from the "
            "record's parameters with the installed swashlab."
        )

    def dominated(e: _Entry, r: dict) -> str:
        if e.row is not None and not e.metrics["stable"]:
            return "– (unstable)"
        return _yes(_dominated_value(e, r))

    status_heads = ["design", "stable", "within physical limits"]
    status_heads += [f"dominated by best of {_name(r)}" for r in compared]
    freq_heads = [
        h
        for o in ("x_R", "x_p")
        for h in (
            f"{o} bandwidth [Hz]",
            f"{o} −3 dB range [Hz]",
            f"{o} peak [dB @ Hz]",
            f"{o} phase @ 10 Hz [deg]",
        )
    ]
    rows_a, rows_b, rows_c, summary = [], [], [], []
    for e in entries:
        m = e.metrics
        within = e.row.get("within_physical_limits") if e.row is not None else None
        if e.kind == "best":
            rec = next(r for r in records if _name(r) == e.record)
            within = _best_within_limits(rec)
        status = [e.label, _yes(m["stable"]), _yes(within), *[dominated(e, r) for r in compared]]
        freq = []
        for o in ("x_R", "x_p"):
            peak = (
                f"{_fmt(m[f'{o}.peak_db'])} @ {_fmt(m[f'{o}.peak_hz'])}"
                if m[f"{o}.peak_db"] is not None
                else "–"
            )
            freq += [
                _fmt(m[f"{o}.bandwidth_hz"]),
                _fmt(m[f"{o}.upper_bandwidth_hz"]),
                peak,
                _fmt(m[f"{o}.phase_deg"], ".1f"),
            ]
        rows_a.append(status + freq)
        rows_b.append(
            [e.label]
            + [
                _fmt(m[f"{o}.{k}"], spec)
                for o in ("x_R", "x_p")
                for k, spec in (
                    ("rise_time_s", ".3g"),
                    ("settling_time_s", ".3g"),
                    ("overshoot_pct", ".3g"),
                )
            ]
            + [_fmt(m["phase_margin_deg"], ".1f"), _fmt(m["gain_margin_db"], ".1f")]
        )
        rows_c.append(
            [e.label]
            + [_fmt(m[f"sine.{k}"], spec, scale) for k, spec, scale in _USAGE_COLUMNS]
            + [_fmt(m[f"step.{k}"], spec, scale) for k, spec, scale in _USAGE_COLUMNS[1:4]]
        )
        summary.append(
            {
                "design": e.label,
                "kind": e.kind,
                "record": e.record,
                "strategy": e.row.get("strategy") if e.row else None,
                "sca": e.row.get("sca") if e.row else None,
                "f2_f1": _num(e.row.get("f2_f1")) if e.row else None,
                "within_physical_limits": within,
                "dominated_by_best": {_name(r): _dominated_value(e, r) for r in compared}
                if e.kind != "best"
                else None,
                "metrics": dict(m),
            }
        )
    params = PlantParameters(**reference["parameters"])
    limits = {k: f(params) for k, (_, f) in HARDWARE_LIMITS.items()}
    rows_c.append(
        [
            "hardware limit",
            "–",
            _fmt(limits["valve_max_opening"], ".3g", 1e3),
            _fmt(limits["pump_share"], ".4g"),
            _fmt(limits["piston_half_stroke"], ".3g", 1e3),
            "–",
            _fmt(limits["valve_max_opening"], ".3g", 1e3),
            _fmt(limits["pump_share"], ".4g"),
            _fmt(limits["piston_half_stroke"], ".3g", 1e3),
        ]
    )
    doc.h(3, "Frequency response")
    doc.table(status_heads + freq_heads, rows_a)
    doc.h(3, "Step response and loop margins")
    doc.table(
        ["design"]
        + [
            h
            for o in ("x_R", "x_p")
            for h in (f"{o} rise [s]", f"{o} settling [s]", f"{o} overshoot [%]")
        ]
        + ["phase margin [deg]", "gain margin [dB]"],
        rows_b,
    )
    doc.h(3, "Actuator usage")
    doc.table(
        [
            "design",
            "sine f [Hz]",
            "sine spool [mm]",
            "sine flow [L/min]",
            "sine piston travel [mm]",
            "sine SCA travel [mm]",
            "step spool [mm]",
            "step flow [L/min]",
            "step piston travel [mm]",
        ],
        rows_c,
    )
    if bode:
        doc.image(
            "bode.png",
            "Bode plots x_i → x_p and x_i → x_R of the stable designs: " + "; ".join(bode) + ".",
        )
    return summary


_USAGE_COLUMNS = (
    ("frequency_hz", ".4g", 1.0),
    ("spool_opening_m", ".3g", 1e3),
    ("flow_l_per_min", ".4g", 1.0),
    ("piston_travel_m", ".3g", 1e3),
    ("sca_travel_m", ".3g", 1e3),
)


def _dominated_value(e: _Entry, record: dict) -> bool | None:
    if e.row is None:
        return None
    row = next(
        (
            x
            for x in record.get("thesis_strategies") or []
            if x["strategy"] == e.row["strategy"] and x.get("sca") == e.row.get("sca")
        ),
        None,
    )
    return None if row is None or "dominated_by_best" not in row else bool(row["dominated_by_best"])


def _best_within_limits(record: dict) -> bool | None:
    """The best design's sine_/step_ constraints (the physical limits) all hold."""
    best = record.get("best") or {}
    rows = [
        c for c in best.get("constraints") or [] if c["constraint"].startswith(("sine_", "step_"))
    ]
    if not rows:
        return None
    return bool(best.get("evaluation", {}).get("stable")) and all(c["satisfied"] for c in rows)


def _verdict(value: bool | None) -> str:
    return {True: "reproduced", False: "not reproduced", None: "cannot be checked"}[value]


def _robust_section(doc: _Doc, records: Sequence[dict]) -> None:
    """Robust (multi-model) records: the robust design beside the nominal optimum."""
    robust = [r for r in records if r.get("robust")]
    if not robust:
        return
    doc.h(2, "Robustness over the parameter box")
    for r in robust:
        info = r["robust"]
        key = next(
            k[len("worst_") :]
            for k in info["robust_design"]
            if k.startswith("worst_") and not k.startswith("worst_feasible") and k != "worst_sample"
        )
        doc.h(3, _name(r))
        ranges = ", ".join(
            f"{n} {_fmt(lo, '.4g')} … {_fmt(hi, '.4g')}" for n, (lo, hi) in info["ranges"].items()
        )
        doc.p(
            f"{info['samples']} plant samples (nominal, "
            f"{'the box vertices, ' if info['vertices'] else ''}Sobol points) over: {ranges}."
        )
        rows = []
        for label, entry in (
            ("robust design", info["robust_design"]),
            ("nominal optimum", info.get("nominal_optimum")),
        ):
            if not entry:
                continue
            rows.append(
                [
                    label,
                    _fmt(entry["nominal_" + key]),
                    _fmt(entry.get("nominal_usable_" + key)),
                    _fmt(entry["worst_" + key]),
                    _fmt(entry["worst_feasible_" + key])
                    if entry.get("worst_feasible_" + key) is not None
                    else "none (violates)",
                    str(entry["samples_violating_constraints"]),
                    _yes(entry["all_samples_stable"]),
                ]
            )
        doc.table(
            [
                "design",
                f"nominal {key}",
                "nominal, 1 cm within the limits",
                f"worst {key}",
                "worst with every constraint",
                "samples violating",
                "all stable",
            ],
            rows,
        )
        usage_at = info.get("usage_at", "each_sample")
        doc.p(
            "Usage limits (pump share, valve opening, stroke for the 1 cm pilot sine) read "
            + (
                "at the guaranteed (worst-case) bandwidth on every sample."
                if usage_at == "guaranteed"
                else "at each sample's own bandwidth."
            )
            + " 'Nominal, 1 cm within the limits' is the highest frequency up to the nominal"
            " bandwidth at which the 1 cm sine stays within them."
        )
        if info.get("nominal_optimum"):
            doc.p(f"Verdict: {_robust_verdict(info, key)}.")


def _robust_verdict(info: dict, key: str) -> str:
    """One sentence comparing the robust design's worst case with the nominal optimum's."""
    r_, n_ = info["robust_design"], info["nominal_optimum"]
    gain = info.get("worst_case_gain")
    feasible = not r_["samples_violating_constraints"]
    parts = []
    if gain is not None and gain > 0:
        parts.append(
            f"the robust design's worst {key} beats the nominal optimum's by {_fmt(gain)} Hz"
        )
    else:
        parts.append(
            f"the robust design's worst {key} is {_fmt(gain)} Hz from the nominal optimum's"
            " (not better in the unconstrained worst case)"
        )
    if feasible:
        parts.append("the robust design meets every constraint on every sample")
    else:
        parts.append(
            f"the robust design still violates a constraint on "
            f"{r_['samples_violating_constraints']} samples"
        )
    if n_["samples_violating_constraints"]:
        parts.append(
            f"the nominal optimum violates a constraint on "
            f"{n_['samples_violating_constraints']} of {info['samples']}"
        )
    parts.append(
        f"robustness costs {_fmt(info.get('cost_at_nominal'))} Hz of 1 cm bandwidth at the"
        " nominal plant"
    )
    return "; ".join(parts)


def _claims_section(doc: _Doc, records: Sequence[dict], reference: dict) -> dict[str, Any]:
    doc.h(2, "What the thesis claims and what this model says")
    t = THESIS_CLAIMS
    doc.p(
        f"The thesis (section 4.4.3) claims that the f2/f1 strategies lift the rotor "
        f"resonance from about {t['peak_from_hz']:g} Hz to about {t['peak_to_hz']:g} Hz with "
        f"a lower peak, and widen the −3 dB range beyond {t['range_beyond_hz']:g} Hz."
    )
    rows = reference.get("thesis_strategies") or []
    if not rows:
        doc.p(
            "No record compares the thesis strategies (`compare.thesis_strategies = true`), "
            "so the claims are not checked here."
        )
        return {"claims": None, "dominance": []}
    c = thesis_claims(rows)
    out = _rotor_output(reference)
    base, v = c["uncontrolled"], c["verdicts"]
    doc.p(
        f"This model ({_name(reference)}: {_KIND_TEXT.get(reference['model'], '')}, output "
        f"{out}) has {c['strategies']} strategy rows, {c['stable']} of them stable. "
        f'"About {t["peak_to_hz"]:g} Hz" is read as at least {c["lift_threshold_hz"]:.3g} Hz '
        f"({t['about']:.0%} below). The uncontrolled FCA has its rotor peak of "
        f"{_fmt(base['peak_db'])} dB at {_fmt(base['peak_hz'])} Hz and a −3 dB range to "
        f"{_fmt(base['upper_bandwidth_hz'])} Hz"
        + (
            ""
            if c["uncontrolled_peak_near_thesis"] is None
            else (
                f' (the thesis\'s "about {t["peak_from_hz"]:g} Hz": '
                f"{'matches' if c['uncontrolled_peak_near_thesis'] else 'does not match'})"
            )
        )
        + "."
    )
    items = []
    hi = c["highest_peak"]
    items.append(
        f"**Rotor resonance lifted to about {t['peak_to_hz']:g} Hz: "
        f"{_verdict(v['resonance_lifted'])}.** "
        + (
            f"The highest rotor peak frequency of a stable strategy is {_fmt(hi['peak_hz'])} Hz "
            f"({hi['label']}, peak {_fmt(hi['peak_db'])} dB), against "
            f"{_fmt(base['peak_hz'])} Hz uncontrolled."
            if hi
            else "No stable strategy."
        )
    )
    lower, lo = c["lower_peak_than_uncontrolled"], c["lowest_peak"]
    items.append(
        f"**A lower rotor peak than the uncontrolled FCA: {_verdict(v['lower_peak'])}.** "
        + (
            f"{len(lower)} of the {c['stable_strategies']} stable strategies other than the "
            f"uncontrolled FCA have a rotor peak below its {_fmt(base['peak_db'])} dB"
            + (
                f" ({sum(bool(x['within_physical_limits']) for x in lower)} of them within the "
                "physical limits)"
                if lower
                else ""
            )
            + (
                ": "
                + "; ".join(
                    f"{x['label']} ({_fmt(x['peak_db'])} dB @ {_fmt(x['peak_hz'])} Hz)"
                    for x in lower
                )
                if lower
                else ""
            )
            + (f". The lowest is {_fmt(lo['peak_db'])} dB ({lo['label']})." if lo else ".")
            if v["lower_peak"] is not None
            else "The uncontrolled FCA or every strategy is "
            "unstable, so there's nothing to compare."
        )
    )
    wide = c["largest_range"]
    items.append(
        f"**−3 dB range beyond {t['range_beyond_hz']:g} Hz: {_verdict(v['range_beyond_15hz'])}.** "
        + (
            f"The largest rotor −3 dB range of a stable strategy is "
            f"{_fmt(wide['upper_bandwidth_hz'])} Hz ({wide['label']}), against "
            f"{_fmt(base['upper_bandwidth_hz'])} Hz uncontrolled."
            if wide
            else "No stable strategy."
        )
    )
    unstable = c["unstable"]
    items.append(
        f"**Unstable strategies: {len(unstable)}.** "
        + ("; ".join(unstable) + "." if unstable else "Every strategy is stable.")
    )
    doc.ul(items)
    dominance = [d for d in (_dominance(r) for r in records) if d is not None]
    if not dominance:
        doc.p(
            "No optimised design was compared with the strategies (`dominated_by_best` is "
            "recorded only for optimised studies), so dominance is not reported."
        )
    texts = []
    for d in dominance:
        within = d["dominates_all_within_limits"]
        texts.append(
            f"**Best design of {d['record']}** ({d['output']} bandwidth "
            f"{_fmt(d['best_bandwidth_hz'])} Hz, peak {_fmt(d['best_peak_db'])} dB) dominates "
            f"{d['dominated']} of the {d['stable_rows']} stable strategies (bandwidth at least "
            f"as high and peak at least as low, one of them strictly) and "
            f"{d['dominated_within_limits']} of the {d['within_limits_rows']} within the "
            f"physical limits; {d['unstable_rows']} unstable strategies have no response to "
            f"compare. Dominates every thesis strategy: "
            f"**{'yes' if d['dominates_all'] else 'no'}**; every strategy within the physical "
            f"limits: **{'n/a (none is)' if within is None else ('yes' if within else 'no')}**."
            + (
                f" Not dominated: {'; '.join(d['not_dominated'])}."
                if d["not_dominated"] and d["dominated"]
                else ""
            )
        )
    doc.ul(texts)
    return {"claims": c, "dominance": dominance}


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------


def _build(records: list[dict], folder: Path) -> None:
    first = records[0]
    reference = next((r for r in records if r.get("thesis_strategies")), first)
    info = _study(first).get("study", {})
    title = f"swashlab study report: {_name(first)}"
    doc = _Doc()
    doc.h(1, title)
    if info.get("description"):
        doc.p(" ".join(str(info["description"]).split()))
    try:
        version = metadata.version("swashlab")
    except metadata.PackageNotFoundError:
        version = "?"
    now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    doc.p(
        f"Records: {', '.join(_name(r) for r in records)}. Generated {now} with swashlab {version}."
    )

    strategy_entries = _strategy_entries(reference)
    entries = _best_entries(records) + strategy_entries
    bode = _bode_figure(entries, folder / "bode.png")
    history = _history_figure(records, folder / "history.png")
    pareto, skipped = _pareto_figure(records, strategy_entries, folder / "pareto.png")

    _provenance_section(doc, records)
    _model_section(doc, records)
    _optimizer_section(doc, records, history)
    if pareto:
        doc.image(
            "pareto.png",
            "Objectives of every trial (light; o feasible, x infeasible), "
            f"the Pareto fronts of {', '.join(pareto)} and the thesis "
            "strategies (black markers).",
        )
    if skipped:
        doc.p(
            f"Not in the Pareto plot (other objectives than {_name(records[0])}'s first "
            f"two): {', '.join(skipped)}."
        )
    _best_section(doc, records)
    _robust_section(doc, records)
    table = _metrics_section(doc, records, entries, reference, bode)
    claims = _claims_section(doc, records, reference)

    (folder / "report.md").write_text(doc.markdown(), encoding="utf-8")
    (folder / "report.html").write_text(doc.html(title), encoding="utf-8")
    figures = (
        ["bode.png"] + (["history.png"] if history else []) + (["pareto.png"] if pareto else [])
    )
    write_json_atomic(
        folder / "summary.json",
        {
            "title": title,
            "generated": now,
            "swashlab_version": version,
            "records": [_name(r) for r in records],
            "strategy_source": _name(reference) if reference.get("thesis_strategies") else None,
            "comparison": table,
            **claims,
            "figures": figures,
            "pareto_records": pareto,
            "pareto_skipped": skipped,
        },
    )


def _looks_like_report(path: Path) -> bool:
    return path.is_dir() and (not any(path.iterdir()) or (path / "report.md").exists())


def write_report(records: list[dict], out: Path) -> Path:
    """Write the report folder of ``records`` (the first is the subject) to ``out``, atomically.

    ``out`` may already hold an earlier report (it is replaced) but nothing else. Returns ``out``.
    """
    if not records:
        raise ValueError("write_report: no records")
    out = Path(out)
    if out.exists() and not _looks_like_report(out):
        raise FileExistsError(f"{out}: exists and is not a report folder; not replacing it")
    records = [_normalise(r) for r in records]
    out.parent.mkdir(parents=True, exist_ok=True)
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
