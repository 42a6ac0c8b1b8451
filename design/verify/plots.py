"""Figures of replayed bench tests (thesis figures 3.6–3.8, 3.24–3.27) and of a verification.

A step test gets three panels, as the thesis's three figures per test: the FCA pilot inputs
(3.6), the cylinder outputs beside the desired −(b/a)·x_i (3.7) and the inlet (supply) pressure
with the chamber pressures (3.8). A sine test gets the same three panels for the driven FCA.
A design's verification gets the large-signal gains beside the small-signal Bode magnitude and
the collective sine's supply pressure and flow demand against the pump (:func:`plot_verification`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swashlab.design.analysis.metrics import frequency_response
from swashlab.models.runs import Run
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

if TYPE_CHECKING:
    from swashlab.design.analysis.evaluation import Design
    from swashlab.design.verify.nonlinear import Verification
    from swashlab.models.rig import RigParameters

__all__ = ["plot_run", "plot_verification"]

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


def plot_verification(
    v: Verification, design: Design, rig_params: RigParameters, path: Path
) -> Path:
    """Two panels: the rotor output's large-signal gains (markers, one colour per pilot
    amplitude) on the small-signal |G|/|G(0)| [dB], and the collective sine's supply pressure
    [MPa] with the flow demand [L/min] against the pump's. Written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (bode, supply) = plt.subplots(1, 2, figsize=(12, 4.6))
    output = design.rotor_output
    a, b, c, d = design.state_space().channel(output, "x_i")
    freqs = [f for r in v.responses for f in r.frequencies_hz] or [v.linear_bandwidth_hz]
    f = np.geomspace(0.5 * min(freqs), 1.5 * max(freqs), 300)
    g = np.abs(frequency_response(a, b, c, d, f))
    dc = abs(complex(frequency_response(a, b, c, d, np.array([0.0]))[0]))
    bode.semilogx(f, 20 * np.log10(g / dc), color="k", label="linear (small signal)")
    for r, colour in zip(v.responses, ("tab:red", "tab:orange", "tab:green"), strict=False):
        if r.frequencies_hz:
            bode.semilogx(
                r.frequencies_hz, r.gains_db, "o-", color=colour, ms=5, lw=1,
                label=f"rig, ±{r.amplitude_m * 1e3:g} mm (−3 dB at {r.bandwidth_hz:.3f} Hz)",
            )  # fmt: skip
    bode.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    bode.xaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    bode.tick_params(axis="x", which="minor", labelsize=7)
    bode.axhline(-3.0, color="grey", ls=":", lw=0.8)
    bode.axvline(v.linear_bandwidth_hz, color="k", ls=":", lw=0.8)
    bode.set_xlabel("pilot frequency [Hz]")
    bode.set_ylabel(f"|{output}/x_i| re DC [dB]")
    bode.set_title(f"Large-signal response, linear bandwidth {v.linear_bandwidth_hz:.3f} Hz")
    collective = next((c for c in v.checks if c.name == "collective"), None)
    if collective is not None and collective.trace is not None:
        t = collective.trace["time"]
        supply.plot(t, collective.trace["P_S"] / 1e6, color="tab:blue", label="supply P_S")
        floor = rig_params.pump_full_flow_pressure / 1e6
        supply.axhline(floor, color="tab:blue", ls="--", lw=0.8, label="regulation end")
        supply.set_ylabel("supply pressure [MPa]", color="tab:blue")
        flow = supply.twinx()
        flow.plot(
            t, collective.trace["Q_demand"] * M3_PER_S_TO_L_PER_MIN, color="tab:red", lw=0.8,
            label="flow demand",
        )  # fmt: skip
        pump = design.params.pump_flow * M3_PER_S_TO_L_PER_MIN
        flow.axhline(pump, color="tab:red", ls="--", lw=0.8, label=f"pump {pump:.1f} L/min")
        flow.set_ylabel("flow demand [L/min]", color="tab:red")
        lines = supply.get_legend_handles_labels()
        more = flow.get_legend_handles_labels()
        supply.legend(
            lines[0] + more[0], lines[1] + more[1], fontsize=7, ncol=4,
            loc="upper center", bbox_to_anchor=(0.5, -0.13),
        )  # fmt: skip
        verdict = "holds" if collective.passed else "does NOT hold"
        supply.set_title(f"Collective sine at the bandwidth: {verdict} the supply")
    else:
        supply.text(0.5, 0.5, "no collective run", ha="center", transform=supply.transAxes)
    supply.set_xlabel("time [s]")
    for ax in (bode, supply):
        ax.grid(True, alpha=0.3)
    bode.legend(fontsize=7)
    # fixed margins (fractions of the 12 x 4.6 in figure) instead of tight_layout, which draws
    # the whole figure once more
    fig.subplots_adjust(left=0.065, right=0.945, bottom=0.175, top=0.93, wspace=0.25)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
