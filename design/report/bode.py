"""Figures (matplotlib, written to files with the non-interactive Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.records import save_figure_atomic
from swashlab.models.linear import StateSpaceData

__all__ = ["bode_overlay"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bode_overlay(
    curves: Sequence[tuple[str, StateSpaceData]],
    outputs: Sequence[str],
    path: str | Path,
    *,
    f_min_hz: float = 0.1,
    f_max_hz: float = 100.0,
    title: str = "",
    styles: Sequence[dict] | None = None,
) -> Path:
    """Bode plots (|G|/|G(0)| in dB, phase re the DC sign) of x_i -> each output, overlaid.

    One column per output; written atomically (temporary file, then rename). ``styles`` (one
    mapping of matplotlib line properties per curve) sets colours and widths, e.g. one colour
    per design family and the best design's line emphasised.
    """
    styles = list(styles) if styles is not None else [{} for _ in curves]
    plt = _pyplot()
    f = np.logspace(np.log10(f_min_hz), np.log10(f_max_hz), 600)
    fig, axes = plt.subplots(
        2, len(outputs), figsize=(6.0 * len(outputs), 6.5), sharex=True, squeeze=False
    )
    for col, output in enumerate(outputs):
        mag_ax, ph_ax = axes[0, col], axes[1, col]
        for (label, ss), style in zip(curves, styles, strict=True):
            a, b, c, d = ss.channel(output, "x_i")
            g = np.ravel(metrics.frequency_response(a, b, c, d, f))
            dc = metrics.dc_gain(a, b, c, d)
            mag_ax.semilogx(f, 20 * np.log10(np.abs(g) / abs(dc)), label=label, **style)
            ph_ax.semilogx(f, metrics.phase_deg(a, b, c, d, frequency_hz=f), label=label, **style)
        mag_ax.axhline(-3.0, color="0.5", lw=0.8, ls="--")
        mag_ax.set_title(f"x_i → {output}")
        mag_ax.set_ylabel("|G| / |G(0)| [dB]")
        ph_ax.set_ylabel("phase re DC sign [deg]")
        ph_ax.set_xlabel("frequency [Hz]")
        for ax in (mag_ax, ph_ax):
            ax.grid(True, which="both", alpha=0.3)
    axes[0, -1].legend(fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title)
    # fixed margins [in] instead of tight_layout, which draws the whole figure once more
    width, height = fig.get_size_inches()
    fig.subplots_adjust(
        left=0.85 / width,
        right=1.0 - 0.2 / width,
        bottom=0.6 / height,
        top=1.0 - (0.75 if title else 0.45) / height,
        wspace=0.95 * len(outputs) / (width - 1.05),
        hspace=0.1,
    )
    return save_figure_atomic(fig, Path(path))
