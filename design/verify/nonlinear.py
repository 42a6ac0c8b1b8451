"""A design checked on the nonlinear rig: large-signal response, shared pump, step, load.

The optimisers work on the linearised loop and guard the hardware with a proxy (a 1 cm pilot
sine at the bandwidth needs at most one FCA's third of the pump). Here the design's controlled
FCA (:func:`~swashlab.design.loop.architecture.controlled_system` with the nonlinear
hydraulics) goes onto the rig of :mod:`swashlab.models.rig` and is simulated:

- **large-signal frequency response** of the rotor output: the Forward FCA driven with a pilot
  sine at the study's amplitude and at 0.3× and 0.1× of it, at frequencies around the linear
  bandwidth (:data:`SWEEP_RATIOS`); each point is the fundamental over whole cycles after the
  transient (:mod:`swashlab.models.extraction`), relative to the linear DC gain. The −3 dB
  bandwidth is interpolated in log frequency between the bracketing points after one
  refinement at their geometric mean; the peak is the largest sampled gain. Only the driven
  FCA moves, so these runs use a one-FCA rig (the other two would draw their null leakage
  only, 0.06 L/min each);
- **collective and cyclic sine** (1 cm at the linear bandwidth) with the three FCAs on the one
  pump: collective x_i = (1, 1, 1)·A, lateral cyclic x_i = (0, 1, −1)·A (thesis table 1.3);
- **the 1 cm step** of the Forward FCA (a tanh step of 1 ms rise instead of eq. 3.1's 0.1 s);
- **the load test**: the load actuator's 5 kN static ± 1 kN dynamic at the linear bandwidth,
  pilot at rest: the cylinder's dynamic compliance against the linear model's |x_p/F_ext|.

Each check gives its numbers, the linear model's figure for the same metric and a one-line
verdict derived from them. A run that fails is a check with ``ok=False`` and the reason.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.architecture import controlled_system
from swashlab.design.verify.stiffness import DEFAULT_BAND_HZ, load_metrics
from swashlab.models.extraction import response
from swashlab.models.replay import Rig, UsagePeaks, usage_peaks
from swashlab.models.rig import RigParameters
from swashlab.models.runs import Waveform

__all__ = [
    "AMPLITUDE_RATIOS",
    "SWEEP_RATIOS",
    "Check",
    "LargeSignal",
    "Verification",
    "verify_design",
]

SWEEP_RATIOS = (0.25, 0.6, 0.85, 1.0, 1.2, 1.5)
"""Sweep frequencies at the study's amplitude, as multiples of the linear rotor bandwidth."""
SMALL_SWEEP_RATIOS = (0.85, 1.0, 1.2)
"""Sweep frequencies at the smaller amplitudes (the bandwidth only; their peak is the linear)."""
AMPLITUDE_RATIOS = (1.0, 0.3, 0.1)
"""Pilot amplitudes of the large-signal response, as multiples of the study's amplitude."""
STEP_RATE = 2000.0  # 1/s: tanh step of ~1 ms rise, a step for any loop below ~100 Hz
STEP_TIME_S = 0.05
SUPPLY_TOLERANCE_PA = 1e4  # P_S within this of the pump's full-flow pressure still "holds"


@dataclass(frozen=True)
class Check:
    """One verification check: its numbers, the linear model's, and the verdict."""

    name: str
    ok: bool
    passed: bool
    verdict: str
    numbers: dict[str, float] = field(default_factory=dict)
    linear: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LargeSignal:
    """Rotor output's large-signal response at one pilot amplitude."""

    amplitude_m: float
    frequencies_hz: tuple[float, ...]
    gains_db: tuple[float, ...]
    phases_deg: tuple[float, ...]
    bandwidth_hz: float
    peak_db: float
    reason: str = ""
    linear_gains_db: tuple[float, ...] = ()
    """The linear model's gains at ``frequencies_hz`` (the same peak definition)."""

    @property
    def linear_peak_db(self) -> float:
        return max(self.linear_gains_db) if self.linear_gains_db else math.nan


@dataclass(frozen=True)
class Verification:
    """Every check of one design on the nonlinear rig."""

    amplitude_m: float
    linear_bandwidth_hz: float
    linear_peak_db: float
    responses: tuple[LargeSignal, ...]
    checks: tuple[Check, ...]
    seconds: float = math.nan

    @property
    def large_signal_bandwidth_hz(self) -> float:
        return self.responses[0].bandwidth_hz if self.responses else math.nan

    def check(self, name: str) -> Check:
        return next(c for c in self.checks if c.name == name)

    def to_dict(self) -> dict:
        return {
            "amplitude_m": self.amplitude_m,
            "linear_bandwidth_hz": self.linear_bandwidth_hz,
            "linear_peak_db": self.linear_peak_db,
            "large_signal_bandwidth_hz": self.large_signal_bandwidth_hz,
            "responses": [asdict(r) for r in self.responses],
            "checks": [c.to_dict() for c in self.checks],
            "seconds": self.seconds,
        }


def _rigs(design: Design, rig_params: RigParameters) -> tuple[Rig, Rig]:
    fca = controlled_system(design.kind, design.structure, hydraulics="nonlinear")
    extra = tuple(design.controller.vector())
    three = Rig(design.params, rig_params, design.kind, fca, extra)
    one = Rig(design.params, rig_params, design.kind, fca, extra, fca_names=("F",))
    return one, three


def settle_time(poles: np.ndarray) -> float:
    """Transient to discard [s]: 1 % of the slowest closed-loop mode, within 0.3..3 s."""
    sigma = np.abs(np.real(poles))
    sigma = sigma[sigma > 0]
    return float(np.clip(4.6 / sigma.min(), 0.3, 3.0)) if sigma.size else 3.0


def _sine_point(rig: Rig, output: str, amplitude: float, f_hz: float, dc: float, settle: float):
    periods = 3
    result = rig.run(settle + periods / f_hz, {"F.x_i": Waveform(0.0, amplitude, f_hz)})
    if not result.ok:
        return None, result.reason
    h = response(result.time, result[f"F.{output}"], result.inputs["F.x_i"], f_hz, settle_s=settle)
    return (20 * math.log10(abs(h) / abs(dc)), math.degrees(np.angle(h / dc))), ""


def _crossing(freqs: list[float], gains: list[float]) -> float:
    """First −3 dB crossing (log-f interpolation); nan when not bracketed."""
    order = np.argsort(freqs)
    f, g = np.asarray(freqs)[order], np.asarray(gains)[order]
    below = np.nonzero(g < -3.0)[0]
    if below.size == 0 or below[0] == 0:
        return math.nan
    i = below[0]
    x0, x1 = math.log(f[i - 1]), math.log(f[i])
    return math.exp(x0 + (x1 - x0) * (g[i - 1] + 3.0) / (g[i - 1] - g[i]))


def large_signal(
    rig: Rig,
    output: str,
    amplitude: float,
    f_linear: float,
    dc: float,
    settle: float,
    ratios: tuple[float, ...] = SWEEP_RATIOS,
) -> LargeSignal:
    """Sweep ``ratios`` × ``f_linear`` plus one refinement of the −3 dB bracket."""
    freqs: list[float] = []
    gains: list[float] = []
    phases: list[float] = []

    def point(f_hz: float) -> str:
        value, reason = _sine_point(rig, output, amplitude, f_hz, dc, settle)
        if value is None:
            return reason
        freqs.append(f_hz)
        gains.append(value[0])
        phases.append(value[1])
        return ""

    for ratio in ratios:
        reason = point(ratio * f_linear)
        if reason:
            return LargeSignal(amplitude, (), (), (), math.nan, math.nan, reason)
    below = [f for f, g in zip(freqs, gains, strict=True) if g < -3.0]
    if below:
        first = min(below)
        above = [f for f, g in zip(freqs, gains, strict=True) if g >= -3.0 and f < first]
        if above:
            point(math.sqrt(max(above) * first))
    order = np.argsort(freqs)
    return LargeSignal(
        amplitude,
        tuple(float(freqs[i]) for i in order),
        tuple(float(gains[i]) for i in order),
        tuple(float(phases[i]) for i in order),
        _crossing(freqs, gains),
        float(max(gains)),
    )


def _usage_numbers(usage: UsagePeaks) -> dict[str, float]:
    return {
        "min_supply_pressure_mpa": usage.min_supply_pressure_pa / 1e6,
        "peak_flow_demand_l_per_min": usage.peak_flow_l_per_min,
        "peak_spool_opening_mm": usage.peak_spool_opening_m * 1e3,
        "spool_saturated_pct": usage.spool_saturated_fraction * 100,
        "min_chamber_pressure_mpa": usage.min_chamber_pressure_pa / 1e6,
        "cavitation": float(usage.cavitation),
    }


def _shared_sine(
    name: str,
    rig: Rig,
    pattern: tuple[float, float, float],
    amplitude: float,
    f_hz: float,
    settle: float,
    linear_flow_per_fca: float,
) -> Check:
    periods = 4
    waves = {
        f"{fca}.x_i": Waveform(0.0, k * amplitude, f_hz)
        for fca, k in zip(("F", "L", "R"), pattern, strict=True)
        if k
    }
    result = rig.run(settle + periods / f_hz, waves)
    if not result.ok:
        return Check(name, False, False, f"simulation failed: {result.reason}")
    usage = usage_peaks(result, rig)
    numbers = _usage_numbers(usage)
    pump = rig.params.pump_flow * 6e4
    floor = rig.rig_params.pump_full_flow_pressure
    holds = usage.min_supply_pressure_pa >= floor - SUPPLY_TOLERANCE_PA
    linear_demand = linear_flow_per_fca * sum(abs(k) for k in pattern)
    verdict = (
        f"{'holds' if holds else 'does NOT hold'} the supply pressure: minimum "
        f"{usage.min_supply_pressure_pa / 1e6:.2f} MPa (pump regulates down to "
        f"{floor / 1e6:.2f} MPa); peak demand {usage.peak_flow_l_per_min:.1f} L/min against "
        f"the pump's {pump:.1f} L/min (linear: {linear_demand:.1f} L/min); spool saturated "
        f"{usage.spool_saturated_fraction * 100:.0f} % of the time"
        + ("; a chamber cavitates" if usage.cavitation else "")
    )
    return Check(
        name,
        True,
        bool(holds and not usage.cavitation),
        verdict,
        numbers,
        {"peak_flow_demand_l_per_min": linear_demand},
    )


def _step(rig: Rig, design: Design, amplitude: float, ev) -> Check:
    result = rig.run(
        1.0, {"F.x_i": Waveform(step=amplitude, step_time=STEP_TIME_S, step_rate=STEP_RATE)}
    )
    if not result.ok:
        return Check("step", False, False, f"simulation failed: {result.reason}")
    usage = usage_peaks(result, rig, names=("F",))
    numbers = _usage_numbers(usage)
    linear = {}
    if ev.step_usage is not None:
        linear = {
            "peak_spool_opening_mm": ev.step_usage.peaks.get("x_v", math.nan) * 1e3,
            "peak_flow_demand_l_per_min": ev.step_usage.peak_flow_l_per_min,
        }
    over = usage.peak_spool_opening_m >= 0.999 * design.params.valve_max_opening
    verdict = (
        f"{amplitude * 100:g} cm step: spool {usage.peak_spool_opening_m * 1e3:.2f} mm "
        f"({'at the 1 mm limit' if over else 'within its limit'}; linear "
        f"{linear.get('peak_spool_opening_mm', math.nan):.2f} mm), peak flow "
        f"{usage.peak_flow_l_per_min:.1f} L/min (linear "
        f"{linear.get('peak_flow_demand_l_per_min', math.nan):.1f}), supply minimum "
        f"{usage.min_supply_pressure_pa / 1e6:.2f} MPa"
    )
    passed = (not over) and not usage.cavitation
    return Check("step", True, passed, verdict, numbers, linear)


def _load(rig: Rig, design: Design, f_hz: float, settle: float) -> Check:
    periods = 4
    waves = {"F.F_ext": Waveform(-5e3, -1e3, f_hz)}
    result = rig.run(settle + periods / f_hz, waves)
    if not result.ok:
        return Check(
            "load", False, False, f"under the 5 kN static load, simulation failed: {result.reason}"
        )
    h = response(result.time, result["F.x_p"], result.inputs["F.F_ext"], f_hz, settle_s=settle)
    stiffness = load_metrics(design, frequencies_hz=(f_hz,))
    linear_compliance = 1.0 / stiffness.at_hz[f_hz]
    compliance = abs(h) * 1e9  # m/N -> µm/kN
    linear = linear_compliance * 1e9
    diff = 20 * math.log10(abs(h) / linear_compliance)
    usage = usage_peaks(result, rig, names=("F",))
    numbers = {"compliance_um_per_kn": compliance, **_usage_numbers(usage)}
    low, high = DEFAULT_BAND_HZ
    verdict = (
        f"5 kN ± 1 kN at {f_hz:.2f} Hz, pilot at rest: cylinder compliance {compliance:.3g} µm/kN "
        f"(linear {linear:.3g}, {diff:+.2f} dB); spool saturated "
        f"{usage.spool_saturated_fraction * 100:.0f} % of the time; chamber minimum "
        f"{usage.min_chamber_pressure_pa / 1e6:.2f} MPa"
        + (" (cavitation)" if usage.cavitation else "")
        + f"; linear dynamic stiffness |F_ext/x_p| min {stiffness.min_n_per_m / 1e6:.3g} kN/mm "
        f"at {stiffness.min_frequency_hz:.3g} Hz ({low:g}–{high:g} Hz)"
    )
    passed = not usage.cavitation and usage.spool_saturated_fraction == 0.0
    linear_numbers = {
        "compliance_um_per_kn": linear,
        "min_dynamic_stiffness_kn_per_mm": stiffness.min_n_per_m / 1e6,
        "min_dynamic_stiffness_hz": stiffness.min_frequency_hz,
    }
    for f, value in stiffness.rotor_compliance_m_per_n.items():
        linear_numbers[f"rotor_compliance_um_per_kn_at_{f:.4g}_hz"] = value * 1e9
    return Check("load", True, passed, verdict, numbers, linear_numbers)


def _linear_gains(design: Design, output: str, dc: float, freqs) -> tuple[float, ...]:
    a, b, c, d = design.state_space().channel(output, "x_i")
    eye = np.eye(a.shape[0])
    return tuple(
        float(
            20
            * math.log10(
                abs(complex(c @ np.linalg.solve(2j * np.pi * f * eye - a, b) + d)) / abs(dc)
            )
        )
        for f in freqs
    )


def _bandwidth_check(big: LargeSignal, amplitude_m: float, f_lin: float, peak_db: float) -> Check:
    """The verdict on the large-signal bandwidth (at least 0.95 × the linear one)."""
    if math.isnan(big.bandwidth_hz):
        low = all(g < -3.0 for g in big.gains_db)
        bound = min(big.frequencies_hz) if low else max(big.frequencies_hz)
        where = f"{'below' if low else 'above'} {bound:.3f} Hz (not bracketed by the sweep)"
        passed, ratio_text = not low, ", vs"
    else:
        ratio = big.bandwidth_hz / f_lin
        where, passed = f"{big.bandwidth_hz:.3f} Hz", ratio >= 0.95
        ratio_text = f" = {ratio:.2f} ×"
    return Check(
        "bandwidth",
        True,
        bool(passed),
        f"large-signal −3 dB bandwidth at {amplitude_m * 100:g} cm {where}{ratio_text} the "
        f"linear {f_lin:.3f} Hz; largest sampled gain {big.peak_db:+.2f} dB (linear at the "
        f"same frequencies {peak_db:+.2f} dB)",
        {"bandwidth_hz": big.bandwidth_hz, "peak_db": big.peak_db},
        {"bandwidth_hz": f_lin, "peak_db": peak_db},
    )


def verify_design(
    design: Design,
    *,
    amplitude_m: float = 0.01,
    rig_params: RigParameters | None = None,
    quick: bool = False,
) -> Verification:
    """Every check of ``design`` on the rig (see the module docstring).

    ``quick`` (the study report's): the large-signal response at the study's amplitude only and
    on :data:`SMALL_SWEEP_RATIOS` (its peak is then the largest gain near the bandwidth).
    """
    import time

    started = time.perf_counter()
    rig_params = rig_params or RigParameters.thesis()
    ev = evaluate(design, usage_amplitude_m=amplitude_m)
    output = design.rotor_output
    if not ev.stable:
        check = Check("linear", True, False, "the linear loop is unstable; nothing to verify")
        return Verification(amplitude_m, math.nan, math.nan, (), (check,))
    channel = ev.channels[output]
    f_lin, dc = channel.bandwidth_hz, channel.dc_gain
    one, three = _rigs(design, rig_params)
    settle = settle_time(ev.poles.values)
    sweeps = tuple(
        large_signal(
            one,
            output,
            ratio * amplitude_m,
            f_lin,
            dc,
            settle,
            SWEEP_RATIOS if ratio == 1.0 and not quick else SMALL_SWEEP_RATIOS,
        )
        for ratio in (AMPLITUDE_RATIOS[:1] if quick else AMPLITUDE_RATIOS)
    )
    responses = tuple(
        dataclasses.replace(r, linear_gains_db=_linear_gains(design, output, dc, r.frequencies_hz))
        for r in sweeps
    )
    checks: list[Check] = []
    big = responses[0]
    if big.reason:
        checks.append(Check("bandwidth", False, False, f"simulation failed: {big.reason}"))
    else:
        checks.append(_bandwidth_check(big, amplitude_m, f_lin, big.linear_peak_db))
    per_fca = ev.sine_usage.peak_flow_l_per_min if ev.sine_usage else math.nan
    for name, pattern in (("collective", (1, 1, 1)), ("cyclic", (0, 1, -1))):
        checks.append(_shared_sine(name, three, pattern, amplitude_m, f_lin, settle, per_fca))
    checks.append(_step(one, design, amplitude_m, ev))
    checks.append(_load(one, design, f_lin, settle))
    return Verification(
        amplitude_m,
        f_lin,
        channel.peak_db,
        responses,
        tuple(checks),
        time.perf_counter() - started,
    )
