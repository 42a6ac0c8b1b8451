"""The report's matplotlib figures: the Bode overlay, the Optuna history and the Pareto plot.

Each writes one PNG and returns what it plotted, so the text names exactly the designs and
records shown; the history and Pareto figures write nothing when there is nothing to plot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swashlab.design.analysis.evaluation import Design
from swashlab.design.optimise.base import UNSTABLE_PENALTY
from swashlab.design.records import save_figure_atomic
from swashlab.design.report.bode import bode_overlay
from swashlab.design.report.designs import Entry
from swashlab.design.report.reading import (
    OUTPUTS,
    metric_of,
    metric_unit,
    num,
    record_name,
    record_study,
)
from swashlab.models.plants import position_outputs

__all__ = [
    "BEST_WIDTH",
    "RECORD_COLOURS",
    "STRATEGY_COLOURS",
    "bode_figure",
    "family_colours",
    "history_figure",
    "pareto_caveats",
    "pareto_figure",
]


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (imported when first plotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


RECORD_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")
"""One colour per record (its best design, its trials and front, its history) in every figure,
in the order the report lists the records."""
STRATEGY_COLOURS = {"none": "#000000", "P": "#7f7f7f", "PI": "#17becf", "PID": "#bcbd22"}
"""One colour per thesis-strategy family (the SCA); the f2/f1 ratio is the line style."""
STRATEGY_DASHES = ("-", "--", "-.", ":")
BEST_WIDTH = 2.8
"""The line width of the first record's best design (the answer); others' best 1.8, the
strategies 0.9."""


def family_colours(records: Sequence[dict]) -> dict[str, str]:
    """Record name -> its colour (:data:`RECORD_COLOURS`, cycled)."""
    names = list(dict.fromkeys(record_name(r) for r in records))
    return {n: RECORD_COLOURS[i % len(RECORD_COLOURS)] for i, n in enumerate(names)}


def _entry_style(entry: Entry, colours: dict[str, str], first: str, ratios: list[float]) -> dict:
    if entry.kind == "best":
        wide = entry.record == first
        return {
            "color": colours.get(entry.record, "C0"),
            "lw": BEST_WIDTH if wide else 1.8,
            "zorder": 5 if wide else 4,
        }
    sca = entry.strategy.sca if entry.strategy is not None else "none"
    ratio = entry.strategy.f2_f1 if entry.strategy is not None else 0.0
    dash = STRATEGY_DASHES[ratios.index(ratio) % len(STRATEGY_DASHES)] if ratio in ratios else "-"
    return {"color": STRATEGY_COLOURS.get(sca, "0.5"), "lw": 0.9, "ls": dash, "alpha": 0.85}


def bode_figure(
    entries: Sequence[Entry], path: Path, colours: dict[str, str] | None = None
) -> list[str]:
    """x_i -> x_p and x_R of the stable designs; returns the labels plotted. Each record's best
    design has its record's colour (the first record's drawn widest, on top); the thesis
    strategies one colour per SCA and one line style per f2/f1."""
    colours = colours or {}
    first = next((e.record for e in entries if e.kind == "best"), "")
    ratios = sorted({e.strategy.f2_f1 for e in entries if e.strategy is not None})
    curves: list[tuple[str, Any]] = []
    styles: list[dict] = []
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
        styles.append(_entry_style(e, colours, first, ratios))
    outputs = (
        position_outputs(entries[0].design.kind)
        if entries and entries[0].design is not None
        else OUTPUTS
    )
    bode_overlay(
        curves,
        outputs,
        path,
        title="Closed loop x_i → output (stable designs; the best design widest)",
        styles=styles,
    )
    return [label for label, _ in curves]


def history_figure(
    records: Sequence[dict], path: Path, colours: dict[str, str] | None = None
) -> list[str]:
    """Best feasible objective vs trial (single-objective Optuna); [] and no file if none."""
    colours = colours or family_colours(records)
    series: dict[str, list[tuple[str, list[int], list[float], float | None]]] = {}
    for r in records:
        optuna = (r.get("optimizer_status") or {}).get("optuna") or {}
        history = optuna.get("history") or []
        points = [(int(n), num(v)) for n, v in history if num(v) is not None]
        if not points:
            continue
        (objective,) = record_study(r).get("objectives", [{}])[:1] or [{}]
        label = f"{objective.get('metric', 'objective')}({objective.get('output', '')})"
        best = r.get("best") or {}
        final = num((best.get("objectives") or {}).get(label)) if best.get("feasible") else None
        series.setdefault(label, []).append(
            (record_name(r), [p[0] for p in points], [p[1] for p in points], final)
        )
    if not series:
        return []
    plt = _pyplot()
    fig, axes = plt.subplots(len(series), 1, figsize=(8.0, 3.6 * len(series)), squeeze=False)
    names = []
    try:
        for ax, (label, items) in zip(axes[:, 0], series.items(), strict=True):
            for k, (name, x, y, final) in enumerate(items):
                colour = colours.get(name, f"C{k % 10}")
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
            unit = metric_unit(metric_of(label))
            ax.set_ylabel(f"{label} [{unit}]" if unit else label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle("Optuna: best feasible objective so far")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return names


def _objective_value(entry: Entry, metric: str, output: str) -> float | None:
    value = entry.metrics.get(f"{output}.{metric}")
    return None if isinstance(value, bool) else value


def _dominates(a: Sequence[float], b: Sequence[float], signs: Sequence[float]) -> bool:
    """Whether point ``a`` is no worse than ``b`` in every objective and better in one."""
    ge = all(s * x >= s * y for x, y, s in zip(a, b, signs, strict=True))
    return ge and any(s * x > s * y for x, y, s in zip(a, b, signs, strict=True))


def pareto_caveats(records: Sequence[dict], fronts: dict[str, list], signs: list[float]) -> list:
    """What the reader must know before trusting the fronts: a quick budget; one record's front
    dominating every point of another's."""
    out = []
    for r in records:
        name = record_name(r)
        if name in fronts and (r.get("provenance") or {}).get("quick"):
            trials = ((r.get("optimizer_status") or {}).get("optuna") or {}).get("trials_complete")
            out.append(
                f"{name} ran at its quick budget ({trials} trials): its front is a first look,"
                " not converged"
            )
    for a, front_a in fronts.items():
        for b, front_b in fronts.items():
            if a != b and front_a and front_b:
                if all(any(_dominates(p, q, signs) for p in front_a) for q in front_b):
                    out.append(f"every point of {b}'s front is dominated by {a}'s")
    return out


def _columns(rows: Sequence[Sequence[float]], count: int) -> list[list[float]]:
    """The first ``count`` columns of a list of points (a scatter plot's x, y, …)."""
    return [[row[i] for row in rows] for i in range(count)]


def _label_column(ax: Any, points: list[tuple[str, float, float]]) -> None:
    """Labels of ``points`` (text, x, y) in a column right of the axes, ordered as the points'
    heights, each joined to its point by a thin line: they cannot overlap one another."""
    if not points:
        return
    ordered = sorted(points, key=lambda p: p[2], reverse=True)
    step = 1.0 / max(len(ordered), 1)
    for i, (text, x, y) in enumerate(ordered):
        ax.annotate(
            text,
            (x, y),
            xytext=(1.03, 1.0 - (i + 0.5) * step),
            textcoords="axes fraction",
            fontsize=7,
            va="center",
            arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.55", "shrinkB": 3},
            annotation_clip=False,
        )


def pareto_figure(
    records: Sequence[dict],
    strategy_entries: Sequence[Entry],
    path: Path,
    colours: dict[str, str] | None = None,
) -> tuple[list[str], list[str], list[str]]:
    """All trials and Pareto fronts of the multi-objective records on one pair of axes: the
    trials light, the front's points as markers (not joined: they are separate designs)
    coloured by the third objective when there is one, the thesis strategies labelled in a
    column beside the axes.

    Returns (records plotted, records left out because their first two objectives differ,
    caveats for the text and the figure).
    """
    multi = [
        r for r in records if "pareto" in ((r.get("optimizer_status") or {}).get("optuna") or {})
    ]
    if not multi:
        return [], [], []
    all_objectives = record_study(multi[0]).get("objectives", [])
    axes_objectives = all_objectives[:2]
    if len(axes_objectives) < 2:
        return [], [], []
    third = all_objectives[2] if len(all_objectives) > 2 else None
    colours = colours or family_colours(records)
    keys = [(o["metric"], o["output"]) for o in axes_objectives]
    directions = [o["direction"] for o in axes_objectives]
    signs = [1.0 if d == "maximize" else -1.0 for d in directions]
    plotted, skipped, fronts = [], [], {}
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11.0, 6.5))
    fig.subplots_adjust(left=0.08, right=0.70, top=0.88, bottom=0.1)
    shapes = ("o", "s", "D", "^", "v", "P")
    mappable = None
    try:
        if third is not None:
            values = [
                num(p["objectives"][2])
                for r in multi
                for p in r["optimizer_status"]["optuna"].get("pareto", [])
                if len(p["objectives"]) > 2 and num(p["objectives"][2]) is not None
            ]
            norm = plt.Normalize(min(values, default=0.0), max(values, default=1.0))
        for k, r in enumerate(multi):
            objectives = record_study(r).get("objectives", [])[:2]
            if [(o["metric"], o["output"]) for o in objectives] != keys:
                skipped.append(record_name(r))
                continue
            name = record_name(r)
            colour = colours.get(name, f"C{k % 10}")
            optuna = r["optimizer_status"]["optuna"]
            worst = [0.0 if d == "maximize" else UNSTABLE_PENALTY for d in directions]
            shown: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
            dropped = 0
            for t in optuna.get("all_trials", []):
                xy = [num(v) for v in t["objectives"][:2]]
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
                        *_columns(pts, 2),
                        s=10,
                        marker=marker,
                        color=colour,
                        alpha=0.18,
                        linewidths=0.7,
                        label=f"{name}: {'feasible' if feasible else 'infeasible'} "
                        f"trials ({len(pts)})",
                    )
            front = [
                [num(v) for v in p["objectives"]]
                for p in optuna.get("pareto", [])
                if None not in (num(p["objectives"][0]), num(p["objectives"][1]))
            ]
            fronts[name] = [f[:2] for f in front]
            if front:
                marker = shapes[k % len(shapes)]
                if third is not None and all(len(f) > 2 and f[2] is not None for f in front):
                    xs, ys, zs = _columns(front, 3)
                    mappable = ax.scatter(
                        xs,
                        ys,
                        c=zs,
                        cmap="viridis",
                        norm=norm,
                        s=46,
                        marker=marker,
                        edgecolors=colour,
                        linewidths=1.4,
                        zorder=4,
                        label=f"{name}: Pareto front ({len(front)}), colour = third objective",
                    )
                else:
                    ax.scatter(
                        *_columns(front, 2),
                        s=40,
                        marker=marker,
                        color=colour,
                        edgecolors="k",
                        linewidths=0.6,
                        zorder=4,
                        label=f"{name}: Pareto front ({len(front)})",
                    )
            if dropped:
                ax.plot([], [], " ", label=f"{name}: {dropped} unstable trials not shown")
            plotted.append(name)
        if mappable is not None:
            unit = metric_unit(third["metric"])
            # below the axes: the right-hand side holds the strategies' labels
            bar = fig.colorbar(mappable, ax=ax, orientation="horizontal", pad=0.12, fraction=0.05)
            bar.set_label(
                f"{third['metric']}({third['output']})"
                + (f" [{unit}]" if unit else "")
                + f", {third['direction']}"
            )
        markers = {"none": "s", "P": "^", "PI": "D", "PID": "v"}
        labels: list[tuple[str, float, float]] = []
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
                edgecolors=STRATEGY_COLOURS.get(sca, "k"),
                linewidths=1.2,
                zorder=5,
                label=f"thesis strategies, SCA {sca}",
            )
            for e, (x, y) in pts:
                ratio = (
                    "uncontrolled" if e.kind == "uncontrolled" else f"f2/f1={e.strategy.f2_f1:g}"
                )
                labels.append((f"SCA {sca}, {ratio}", x, y))
        for i, (metric, output) in enumerate(keys):
            unit = metric_unit(metric)
            text = f"{metric}({output})" + (f" [{unit}]" if unit else "") + f", {directions[i]}"
            (ax.set_xlabel if i == 0 else ax.set_ylabel)(text)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        _label_column(ax, labels)
        caveats = pareto_caveats(multi, fronts, signs)
        title = "Objectives of all trials, the Pareto fronts and the thesis strategies"
        if caveats:
            title += "\nCaveat: " + "; ".join(caveats)
        ax.set_title(title, fontsize=9 if caveats else 11)
        save_figure_atomic(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return plotted, skipped, caveats
