"""A sweep's plots: metric histograms and a median-per-bin heatmap over two parameters."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.records import save_figure_atomic
from swashlab.design.robustness.sweep.engine import metric_columns
from swashlab.design.robustness.sweep.schema import canonical
from swashlab.design.robustness.sweep.summary import SAMPLES_FILE, write_summary
from swashlab.design.study.validation import unknown_choice
from swashlab.models.errors import BadInput

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = [
    "DEFAULT_HEATMAP",
    "HISTOGRAMS",
    "check_heatmap",
    "default_heatmap",
    "heatmap_from_samples",
    "heatmap_name",
    "plot_heatmap",
    "plot_histograms",
]

DEFAULT_HEATMAP = "x_R.peak_db"
"""The heatmap's metric when none is asked for."""
HISTOGRAMS = (
    ("x_R.bandwidth_hz", "x_R bandwidth [Hz]"),
    ("x_R.peak_db", "x_R resonant peak [dB re DC]"),
    ("phase_margin_deg", "phase margin at the valve [deg]"),
)
"""(metric column, axis label) of each histogram panel."""


def check_heatmap(sweep: Sweep, heatmap: Sequence[str]) -> tuple[str, str, str]:
    """``(metric, x, y)`` checked against the sweep's columns; a ValueError names the problem."""
    if len(heatmap) != 3:
        raise BadInput("--heatmap: expected METRIC PARAM_X PARAM_Y")
    metric, px, py = heatmap
    columns = [k for k in metric_columns(sweep) if k != "stable"]
    if metric not in columns:
        raise BadInput(f"--heatmap: {unknown_choice(metric, columns, 'metric ')}")
    names = list(sweep.variables)
    for p in (px, py):
        if canonical(p) not in names:
            raise BadInput(f"--heatmap: {unknown_choice(p, names, 'swept parameter ')}")
    if canonical(px) == canonical(py):
        raise BadInput("--heatmap: PARAM_X and PARAM_Y must differ")
    return metric, canonical(px), canonical(py)


def default_heatmap(sweep: Sweep) -> tuple[str, str, str] | None:
    """``x_R.peak_db`` over the first two swept parameters (None with one parameter)."""
    names = sweep.variables
    return (DEFAULT_HEATMAP, names[0], names[1]) if len(names) >= 2 else None


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bounds_of(summary: Mapping[str, Any], key: str) -> list[float]:
    out = []
    for c in summary["yield"]["constraints"]:
        label = {"x_R.peak_db": "peak_db(x_R)", "x_R.bandwidth_hz": "bandwidth_hz(x_R)"}.get(
            key, key
        )
        if c["constraint"] == label:
            out += [v for v in (c["min"], c["max"]) if isinstance(v, int | float)]
    return out


def plot_histograms(path: Path, kept, stable, summary) -> str:
    """Histograms of :data:`HISTOGRAMS` over the stable samples, nominal and bounds marked."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(HISTOGRAMS), figsize=(5.0 * len(HISTOGRAMS), 3.8))
    for ax, (key, label) in zip(axes, HISTOGRAMS, strict=True):
        v = kept[key][stable]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(80, max(10, int(np.sqrt(v.size)))), color="C0", alpha=0.8)
        nominal = summary["nominal"].get(key)
        if isinstance(nominal, float) and math.isfinite(nominal):
            ax.axvline(nominal, color="k", lw=1.2, label="nominal")
        for bound in _bounds_of(summary, key):
            ax.axvline(bound, color="C3", lw=1.2, ls="--", label="constraint")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(
        f"{summary['sweep']['name']}: {summary['stable_count']} stable of "
        f"{summary['sweep']['samples']} samples"
    )
    fig.tight_layout()
    return save_figure_atomic(fig, path).name


def heatmap_name(metric: str, px: str, py: str) -> str:
    """The heatmap's file name in the results folder."""
    return f"heatmap-{metric}-{px}-{py}.png"


def plot_heatmap(
    out_dir: Path,
    heatmap: Sequence[str],
    values: np.ndarray,
    stable: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    summary: Mapping[str, Any],
    *,
    bins: int | None = None,
) -> Path:
    """Median of ``values`` per (x, y) bin over the stable samples, as a PNG (atomic)."""
    plt = _pyplot()
    metric, px, py = heatmap
    ranges = summary["ranges"]
    x_lo, x_hi = ranges[px]["low"], ranges[px]["high"]
    y_lo, y_hi = ranges[py]["low"], ranges[py]["high"]
    if bins is None:
        if summary["sweep"]["sampler"] == "grid":
            bins = summary["sweep"]["grid_points"]
        elif summary["sweep"]["sampler"] == "vertices":
            bins = 2
        else:
            bins = int(np.clip(np.sqrt(values.size / 25.0), 4, 40))
    ok = stable & np.isfinite(values)
    ix = np.clip(((x[ok] - x_lo) / (x_hi - x_lo) * bins).astype(int), 0, bins - 1)
    iy = np.clip(((y[ok] - y_lo) / (y_hi - y_lo) * bins).astype(int), 0, bins - 1)
    grid = np.full(bins * bins, np.nan)
    if ok.any():
        key = iy * bins + ix
        v = values[ok]
        order = np.lexsort((v, key))
        key, v = key[order], v[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        counts = np.diff(np.r_[starts, key.size])
        grid[key[starts]] = 0.5 * (v[starts + (counts - 1) // 2] + v[starts + counts // 2])
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    mesh = ax.imshow(
        grid.reshape(bins, bins),
        origin="lower",
        extent=(x_lo, x_hi, y_lo, y_hi),
        aspect="auto",
        cmap="viridis",
        interpolation="nearest",
    )
    fig.colorbar(mesh, ax=ax, label=f"median {REGISTRY.label(metric)}")
    nx, ny = ranges[px]["nominal"], ranges[py]["nominal"]
    ax.plot([nx], [ny], marker="+", color="w", ms=12, mew=2, label="nominal")
    ax.set_xlabel(f"{px} [{ranges[px]['unit']}]")
    ax.set_ylabel(f"{py} [{ranges[py]['unit']}]")
    ax.set_title(f"{summary['sweep']['name']}: median {metric} per bin (stable samples)")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return save_figure_atomic(fig, out_dir / heatmap_name(metric, px, py))


def heatmap_from_samples(out_dir: Path, heatmap: Sequence[str], summary: dict[str, Any]) -> Path:
    """Redraw a heatmap from a finished sweep's ``samples.parquet`` (three columns read)."""
    import pyarrow.parquet as pq

    metric, px, py = heatmap
    table = pq.read_table(out_dir / SAMPLES_FILE, columns=["sample", "stable", metric, px, py])
    drawn = table.column("sample").to_numpy() > 0
    col = {k: table.column(k).to_numpy(zero_copy_only=False)[drawn] for k in (metric, px, py)}
    stable = table.column("stable").to_numpy(zero_copy_only=False)[drawn].astype(bool)
    path = plot_heatmap(
        out_dir, heatmap, col[metric].astype(float), stable, col[px], col[py], summary
    )
    summary.setdefault("files", {}).setdefault("plots", {})[f"heatmap {metric}"] = path.name
    write_summary(out_dir, summary)
    return path
