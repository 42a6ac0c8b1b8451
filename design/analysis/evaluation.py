"""Every metric of one design: both outputs' frequency and step metrics, margins, poles, usage.

A *design* is a plant kind, a :class:`ControllerStructure`, the plant's parameters (the layshaft
ratio K_ls among them) and the :class:`ControllerParameters`. :func:`evaluate` is the one-at-a-
time reference path; :mod:`swashlab.design.analysis.batch` evaluates many samples at once and is
tested against it.

Physical usage (so designs stay buildable): for a pilot sine (default 1 cm at the rotor output's
−3 dB frequency) and for a 1 cm pilot step, the peak spool opening, load flow (L/min; the pump
delivers the load flow plus leakage), piston travel and SCA / feedback-actuator travel, from the
linear model. The hardware limits they are compared against are plant parameters.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg as sla

from swashlab.design.analysis import metrics
from swashlab.design.analysis.load import load_metrics
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.loop.design import Design
from swashlab.design.loop.strategies import Strategy
from swashlab.models.linear import StateSpaceData
from swashlab.models.plants import position_outputs
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "ChannelMetrics",
    "Design",
    "Evaluation",
    "Usage",
    "evaluate",
    "evaluate_strategies",
    "sine_usage",
    "step_usage",
    "usage_signals",
]

USAGE_SIGNALS = REGISTRY.usage_signals


@dataclass(frozen=True)
class ChannelMetrics:
    """Metrics of one x_i -> output channel (frequencies in Hz, phase in degrees)."""

    output: str
    dc_gain: float
    bandwidth_hz: float
    upper_bandwidth_hz: float
    peak_db: float
    peak_hz: float
    has_peak: bool
    phase_deg: float
    phase_frequency_hz: float
    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float


@dataclass(frozen=True)
class Usage:
    """Peak amplitudes [SI; flow also in L/min] of the usage signals for one test input."""

    test: str
    amplitude_m: float
    frequency_hz: float
    peaks: dict[str, float]

    @property
    def peak_flow_l_per_min(self) -> float:
        return self.peaks.get("Q_L", math.nan) * M3_PER_S_TO_L_PER_MIN


@dataclass(frozen=True)
class Evaluation:
    """The record of one design's evaluation."""

    stable: bool
    max_real_pole: float
    channels: dict[str, ChannelMetrics]
    margins: metrics.LoopMargins | None
    poles: metrics.PoleData
    sine_usage: Usage | None
    step_usage: Usage | None
    load: dict[str, dict[str, float]] | None = None
    """Per position output, :func:`~swashlab.design.analysis.load.load_metrics` [N/m, Hz]."""

    def to_dict(self) -> dict:
        return {
            "stable": self.stable,
            "max_real_pole": self.max_real_pole,
            "channels": {k: asdict(v) for k, v in self.channels.items()},
            "margins": asdict(self.margins) if self.margins else None,
            "poles": [
                {
                    "re": float(z.real),
                    "im": float(z.imag),
                    "natural_frequency_hz": float(f),
                    "damping_ratio": float(d),
                }
                for z, f, d in zip(
                    self.poles.values,
                    self.poles.natural_frequency_hz,
                    self.poles.damping_ratio,
                    strict=True,
                )
            ],
            "sine_usage": _usage_dict(self.sine_usage),
            "step_usage": _usage_dict(self.step_usage),
            "load": self.load,
        }


def _usage_dict(usage: Usage | None) -> dict | None:
    if usage is None:
        return None
    return {**asdict(usage), "peak_flow_l_per_min": usage.peak_flow_l_per_min}


def usage_signals(ss: StateSpaceData) -> list[str]:
    names = [s.name for s in ss.outputs]
    return [n for n in USAGE_SIGNALS if n in names]


def _channel(ss: StateSpaceData, output: str, phase_hz: float) -> ChannelMetrics:
    a, b, c, d = ss.channel(output, "x_i")
    peak = metrics.resonant_peak(a, b, c, d)
    step = metrics.step_metrics(a, b, c, d)
    return ChannelMetrics(
        output=output,
        dc_gain=metrics.dc_gain(a, b, c, d),
        bandwidth_hz=metrics.bandwidth_hz(a, b, c, d),
        upper_bandwidth_hz=metrics.upper_bandwidth_hz(a, b, c, d),
        peak_db=peak.magnitude_db,
        peak_hz=peak.frequency_hz,
        has_peak=peak.exists,
        phase_deg=float(metrics.phase_deg(a, b, c, d, frequency_hz=phase_hz)),
        phase_frequency_hz=phase_hz,
        rise_time_s=step.rise_time_s,
        settling_time_s=step.settling_time_s,
        overshoot_pct=step.overshoot_pct,
    )


def sine_usage(ss: StateSpaceData, amplitude_m: float, frequency_hz: float) -> Usage:
    """Peak amplitudes of the usage signals for a pilot sine, from |G(j2πf)|."""
    peaks = {}
    for name in usage_signals(ss):
        a, b, c, d = ss.channel(name, "x_i")
        g = metrics.frequency_response(a, b, c, d, frequency_hz)
        peaks[name] = float(np.abs(np.ravel(g)[0]) * amplitude_m)
    return Usage("sine", amplitude_m, frequency_hz, peaks)


def step_usage(ss: StateSpaceData, amplitude_m: float, *, samples: int = 4000) -> Usage:
    """Peak |y(t)| of the usage signals for a pilot step, exact on a time grid (expm).

    The horizon is 8 time constants of the slowest pole (0.2..20 s); the grid resolves the
    fastest relevant dynamics to a few per cent of a peak, and t = 0⁺ (feedthrough) is included.
    """
    names = usage_signals(ss)
    i_in = [s.name for s in ss.inputs].index("x_i")
    rows = [[s.name for s in ss.outputs].index(n) for n in names]
    poles = np.linalg.eigvals(ss.A)
    slowest = np.min(np.abs(poles.real[poles.real < 0])) if np.any(poles.real < 0) else 1.0
    horizon = float(np.clip(8.0 / slowest, 0.2, 20.0))
    dt = horizon / samples
    n = ss.A.shape[0]
    # exact zero-order-hold discretisation of x' = A x + B u for a constant u
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = ss.A * dt
    big[:n, n] = ss.B[:, i_in] * dt
    phi = sla.expm(big)
    ad, bd = phi[:n, :n], phi[:n, n]
    c, d = ss.C[rows, :], ss.D[rows, i_in]
    x = _step_states(ad, bd * amplitude_m, samples)
    peak = np.maximum(np.abs(d * amplitude_m), np.abs(c @ x + (d * amplitude_m)[:, None]).max(1))
    return Usage("step", amplitude_m, 0.0, {k: float(v) for k, v in zip(names, peak, strict=True)})


def _step_states(ad: np.ndarray, bu: np.ndarray, samples: int) -> np.ndarray:
    """States x_1..x_samples (columns) of x_k = ad x_(k-1) + bu from x_0 = 0, by doubling.

    x_(k+m) = x_m + ad^m x_k, so each doubling of the known block is one matrix product: about
    log2(samples) products instead of ``samples`` steps of a Python loop (same values to ~1e-14).
    """
    x = np.empty((ad.shape[0], samples))
    x[:, 0] = bu
    known, power = 1, ad
    while known < samples:
        more = min(known, samples - known)
        x[:, known : known + more] = x[:, known - 1 : known] + power @ x[:, :more]
        known += more
        if known < samples:
            power = power @ power
    return x


@one_blas_thread
def evaluate(
    design: Design,
    *,
    phase_frequency_hz: float = 10.0,
    usage_amplitude_m: float = 0.01,
    usage_frequency_hz: float | None = None,
) -> Evaluation:
    """All metrics of ``design``; an unstable design is a result with ``stable=False``.

    ``usage_frequency_hz`` defaults to the rotor output's −3 dB frequency (the cylinder's for the
    1-mass model).
    """
    ss = design.state_space()
    pole_data = metrics.poles(ss.A)
    stable = metrics.is_stable(ss.A)
    max_real = float(np.max(pole_data.values.real))
    if not stable:
        return Evaluation(False, max_real, {}, None, pole_data, None, None)
    outputs = position_outputs(design.kind)
    channels = {o: _channel(ss, o, phase_frequency_hz) for o in outputs}
    broken = design.state_space(break_at_valve=True)
    a, b, c, d = broken.channel("x_v_cmd", "x_v_break")
    margins = metrics.loop_margins(a, -b, c, -d)  # L = -x_v_cmd/x_v_break
    f_usage = usage_frequency_hz
    if f_usage is None:
        f_usage = channels[design.rotor_output].bandwidth_hz
    sine = sine_usage(ss, usage_amplitude_m, f_usage) if math.isfinite(f_usage) else None
    step = step_usage(ss, usage_amplitude_m)
    load = {o: load_metrics(ss, o) for o in outputs}
    return Evaluation(True, max_real, channels, margins, pole_data, sine, step, load)


def evaluate_strategies(items: list[Strategy]) -> list[tuple[Strategy, Evaluation]]:
    """Each thesis strategy beside its evaluation, in the order given."""
    return [(s, evaluate(s.design)) for s in items]
