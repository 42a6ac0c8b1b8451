"""The report's matplotlib figures: the Bode overlay, the Optuna history and the Pareto plot.

Each writes one PNG and returns what it plotted, so the text names exactly the designs and
records shown; the history and Pareto figures write nothing when there is nothing to plot.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from swashlab.design.analysis.evaluation import Design
from swashlab.design.optimise.search import UNSTABLE_PENALTY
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

__all__ = ["bode_figure", "history_figure", "pareto_figure"]


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (imported when first plotted)."""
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


def bode_figure(entries: Sequence[Entry], path: Path) -> list[str]:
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
        position_outputs(entries[0].design.kind)
        if entries and entries[0].design is not None
        else OUTPUTS
    )
    with _many_colours():
        bode_overlay(curves, outputs, path, title="Closed loop x_i → output (stable designs)")
    return [label for label, _ in curves]


def history_figure(records: Sequence[dict], path: Path) -> list[str]:
    """Best feasible objective vs trial (single-objective Optuna); [] and no file if none."""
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


def pareto_figure(
    records: Sequence[dict], strategy_entries: Sequence[Entry], path: Path
) -> tuple[list[str], list[str]]:
    """All trials and Pareto fronts of the multi-objective records on one pair of axes.

    Returns (records plotted, records left out because their first two objectives differ).
    """
    multi = [
        r for r in records if "pareto" in ((r.get("optimizer_status") or {}).get("optuna") or {})
    ]
    if not multi:
        return [], []
    axes_objectives = record_study(multi[0]).get("objectives", [])[:2]
    if len(axes_objectives) < 2:
        return [], []
    keys = [(o["metric"], o["output"]) for o in axes_objectives]
    directions = [o["direction"] for o in axes_objectives]
    plotted, skipped = [], []
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 6.0))
    try:
        for k, r in enumerate(multi):
            objectives = record_study(r).get("objectives", [])[:2]
            if [(o["metric"], o["output"]) for o in objectives] != keys:
                skipped.append(record_name(r))
                continue
            colour, name = f"C{k % 10}", record_name(r)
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
                (num(p["objectives"][0]), num(p["objectives"][1])) for p in optuna.get("pareto", [])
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
            unit = metric_unit(metric)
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
