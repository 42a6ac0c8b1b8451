"""Figures of replayed bench tests in the manner of thesis figures 3.6–3.8 and 3.24–3.27.

A step test gets three panels, as the thesis's three figures per test: the FCA pilot inputs
(3.6), the cylinder outputs beside the desired −(b/a)·x_i (3.7) and the inlet (supply) pressure
with the chamber pressures (3.8). A sine test gets the same three panels for the driven FCA.
"""

from __future__ import annotations

from pathlib import Path

from swashlab.models.runs import Run

__all__ = ["plot_run"]

COLOURS = {"F": "tab:blue", "L": "tab:orange", "R": "tab:green"}
NAMES = {"F": "Forward", "L": "Left", "R": "Right"}


def plot_run(
    result: Run, title: str, path: Path, fcas: tuple[str, ...], lever_ratio: float
) -> Path:
    """Write the three-panel figure of ``result`` to ``path`` (PNG) and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    t = result.time
    for name in fcas:
        colour = COLOURS.get(name, "k")
        x_i = result.inputs[f"{name}.x_i"]
        axes[0].plot(t, x_i * 1e3, color=colour, label=f"{NAMES.get(name, name)} FCA")
        axes[1].plot(t, result[f"{name}.x_p"] * 1e3, color=colour, label=f"{name} output")
        axes[1].plot(
            t, -lever_ratio * x_i * 1e3, color=colour, ls="--", lw=0.8, label=f"{name} desired"
        )
        axes[2].plot(t, result[f"{name}.P_A"] / 1e6, color=colour, lw=0.8, label=f"{name} P_A")
        axes[2].plot(
            t, result[f"{name}.P_B"] / 1e6, color=colour, lw=0.8, ls=":", label=f"{name} P_B"
        )
    axes[2].plot(t, result["P_S"] / 1e6, color="k", label="supply (inlet) P_S")
    axes[0].set_ylabel("pilot input x_i [mm]")
    axes[1].set_ylabel("cylinder output x_p [mm]")
    axes[2].set_ylabel("pressure [MPa]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    axes[0].set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
