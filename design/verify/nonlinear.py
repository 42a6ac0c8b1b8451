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

Cost: the linear loop is built, decomposed and evaluated once per verification (only what the
checks need of :func:`~swashlab.design.analysis.evaluation.evaluate`); the rigs integrate at
the highest BDF order the closed loop's modes allow (:func:`~swashlab.models.runs.bdf_max_order`:
3 for the main study's best design, whose saturated and end-stop runs then take 26-51 % less
time, with the numbers of order 2 within 0.004 dB, 0.013° and 0.06 %).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.analysis.evaluation import Design, Usage, sine_usage, step_usage
from swashlab.design.analysis.modal import ModalStack
from swashlab.design.loop.architecture import controlled_system
from swashlab.design.progress import SILENT, Progress
from swashlab.design.verify.stiffness import DEFAULT_BAND_HZ, load_metrics
from swashlab.models.extraction import response
from swashlab.models.replay import Rig, UsagePeaks, usage_peaks
from swashlab.models.rig import RigParameters
from swashlab.models.runs import Waveform, bdf_max_order

__all__ = [
    "AMPLITUDE_RATIOS",
    "SETTLE_TOLERANCE",
    "SWEEP_PERIODS",
    "SWEEP_RATIOS",
    "USAGE_OUTPUTS",
    "Check",
    "LargeSignal",
    "Settle",
    "Verification",
    "accept_design",
    "settle_time",
    "transient_settle",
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
SETTLE_MIN_S, SETTLE_MAX_S = 0.3, 3.0
SETTLE_TOLERANCE = 1e-4
"""Largest transient left in a fitted phasor, relative to the steady amplitude (linear loop):
1e-4 is 0.0009 dB and 0.006°, against the 0.05 dB / 0.5° of the small-signal check; the
large-signal runs' modes the linear loop only approximates (measured on the main study's best
design against the 3 s slowest-mode rule: ``tests/verify/test_verify_design.py``)."""
SWEEP_PERIODS = 3
"""Whole cycles fitted per large-signal sine point."""
USAGE_OUTPUTS = ("x_p", "x_R", "x_v", "Q_L")
"""Outputs whose transient must have died before a sine test's fit and peaks."""


@dataclass(frozen=True)
class Check:
    """One verification check: its numbers, the linear model's, and the verdict."""

    name: str
    ok: bool
    passed: bool
    verdict: str
    numbers: dict[str, float] = field(default_factory=dict)
    linear: dict[str, float] = field(default_factory=dict)
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False, compare=False)
    """Time series [SI] for the report's figures (``time``, ``P_S``, ``Q_demand``); not in
    :meth:`to_dict`."""

    def to_dict(self) -> dict:
        out = asdict(dataclasses.replace(self, trace=None))
        out.pop("trace")
        return out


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
    """Pilot amplitude the study names for its large-signal checks [m]."""
    linear_bandwidth_hz: float
    """The linear loop's -3 dB bandwidth of the rotor output [Hz]: the small-signal reference
    the large-signal bandwidths are compared with."""
    linear_peak_db: float
    """The linear loop's resonance peak of the rotor output [dB]."""
    responses: tuple[LargeSignal, ...]
    """Large-signal frequency responses, one per pilot amplitude (``AMPLITUDE_RATIOS`` order:
    the study's amplitude first)."""
    checks: tuple[Check, ...]
    """The verdicts, one per check, in the order they ran."""
    seconds: float = math.nan
    """Wall time of the whole verification [s]."""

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


class _Loop:
    """The design's closed linear loop, built and decomposed once per verification: its state
    space, its modes, the residues of each channel and each settle already computed."""

    def __init__(self, design: Design) -> None:
        self.ss = design.state_space()
        self.modal = ModalStack(np.asarray(self.ss.A, float)[None])
        self.lam = self.modal.lam[0]
        self._names = {s.name for s in self.ss.outputs}
        self._channels: dict[tuple[str, str], tuple | None] = {}
        self.settles: dict[tuple, float] = {}

    def _channel(self, output: str, input_name: str) -> tuple | None:
        key = (output, input_name)
        if key not in self._channels:
            value = None
            if output in self._names:
                _, b, c, d = self.ss.channel(output, input_name)
                b1, c1 = np.asarray(b, float)[None], np.asarray(c, float)[None]
                value = (self.modal.residues(b1, c1)[0], b1, c1, d)
            self._channels[key] = value
        return self._channels[key]

    def residues(self, output: str, input_name: str) -> tuple[np.ndarray, float] | None:
        """(residues r_k, feedthrough d) of ``input_name`` -> ``output``; None if no such
        output."""
        channel = self._channel(output, input_name)
        return None if channel is None else (channel[0], channel[3])

    def gain(self, output: str, input_name: str, f_hz: np.ndarray) -> np.ndarray:
        """|G(j2πf)| of ``input_name`` -> ``output`` on the modal core (direct solves where
        it is ill-conditioned)."""
        r, b1, c1, d = self._channel(output, input_name)
        w = 2 * np.pi * np.asarray(f_hz, float)[None]
        return np.abs(self.modal.response(r[None], b1, c1, np.array([d], float), w)[0])


@dataclass(frozen=True)
class _Linear:
    """What the checks need of the linear loop (the same functions as ``evaluate``'s, on one
    state space: the full evaluation's margins, step metrics and load band are not needed)."""

    stable: bool
    poles: np.ndarray
    bandwidth_hz: float
    dc_gain: float
    peak_db: float
    sine: Usage | None
    step: Usage | None


def _linear(design: Design, loop: _Loop, amplitude_m: float) -> _Linear:
    ss = loop.ss
    poles = metrics.poles(ss.A).values
    if not metrics.is_stable(ss.A):
        return _Linear(False, poles, math.nan, math.nan, math.nan, None, None)
    a, b, c, d = ss.channel(design.rotor_output, "x_i")
    f_lin = metrics.bandwidth_hz(a, b, c, d)
    sine = sine_usage(ss, amplitude_m, f_lin) if math.isfinite(f_lin) else None
    return _Linear(
        True,
        poles,
        f_lin,
        metrics.dc_gain(a, b, c, d),
        metrics.resonant_peak(a, b, c, d).magnitude_db,
        sine,
        step_usage(ss, amplitude_m),
    )


def _rigs(design: Design, rig_params: RigParameters, poles: np.ndarray) -> tuple[Rig, Rig]:
    """The one-FCA and three-FCA rigs of the design, integrated at the BDF order its closed
    loop's modes allow (:func:`~swashlab.models.runs.bdf_max_order`)."""
    fca = controlled_system(design.kind, design.structure, hydraulics="nonlinear")
    extra = tuple(design.controller.vector())
    order = bdf_max_order(poles)
    three = Rig(design.params, rig_params, design.kind, fca, extra, max_order=order)
    one = Rig(design.params, rig_params, design.kind, fca, extra, ("F",), order)
    return one, three


def settle_time(poles: np.ndarray) -> float:
    """Transient to discard [s]: 1 % of the slowest closed-loop mode, within 0.3..3 s."""
    sigma = np.abs(np.real(poles))
    sigma = sigma[sigma > 0]
    return float(np.clip(4.6 / sigma.min(), SETTLE_MIN_S, SETTLE_MAX_S)) if sigma.size else 3.0


def transient_settle(
    design: Design,
    input_name: str,
    outputs: tuple[str, ...],
    freqs_hz,
    periods: int,
    *,
    loop: _Loop | None = None,
) -> float:
    """Transient to discard [s] before fitting ``periods`` whole cycles, from the linear loop.

    A sine ``A·sin(ωt)`` switched on at rest leaves, in each output, the modes
    ``c_k·e^{λ_k t}`` with ``c_k = A·r_k·ω/(λ_k² + ω²)`` (r_k the channel's residues). Over a
    window of whole cycles [t0, t0 + T] the fit's phasor picks up at most
    ``|c_k|·2·e^{σ_k t0}·|e^{(λ_k − jω)T} − 1| / (|λ_k − jω|·T)`` of each: a slow mode with a
    small residue (an SCA integrator's) barely leaks into the fundamental. The settle is the
    first t0 (10 ms steps, :data:`SETTLE_MIN_S`..:data:`SETTLE_MAX_S`) where the sum is below
    :data:`SETTLE_TOLERANCE` of the steady amplitude, for every output and frequency; the
    slowest-mode rule (:func:`settle_time`) waited 3 s for the main study's best design where
    this needs about 0.5 s. ``loop``: the design's decomposition, when the caller has one.
    """
    loop = loop if loop is not None else _Loop(design)
    lam = loop.lam
    t0 = np.arange(SETTLE_MIN_S, SETTLE_MAX_S + 1e-9, 0.01)
    worst = SETTLE_MIN_S
    for output in outputs:
        channel = loop.residues(output, input_name)
        if channel is None:
            continue
        r, d = channel
        for f in freqs_hz:
            w = 2 * np.pi * f
            steady = abs(d + np.sum(r / (1j * w - lam)))
            if not (steady > 0 and math.isfinite(steady)):
                continue
            z, window = lam - 1j * w, periods / f
            leak = 2 * np.abs(np.expm1(z * window)) / (np.abs(z) * window)
            weight = np.abs(r * w / (lam**2 + w**2)) * leak / steady
            error = np.exp(np.outer(t0, lam.real)) @ weight
            ok = np.flatnonzero(error <= SETTLE_TOLERANCE)
            worst = max(worst, float(t0[ok[0]]) if ok.size else SETTLE_MAX_S)
    return worst


def _sine_point(rig: Rig, output: str, amplitude: float, f_hz: float, dc: float, settle):
    waves = {"F.x_i": Waveform(0.0, amplitude, f_hz)}
    result, settle = _settled_run(rig, settle, f_hz, SWEEP_PERIODS, waves, ("F",))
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
    settle: float | Callable[[float], float],
    ratios: tuple[float, ...] = SWEEP_RATIOS,
    progress: Progress = SILENT,
) -> LargeSignal:
    """Sweep ``ratios`` × ``f_linear`` plus one refinement of the −3 dB bracket; ``progress``
    hears one line per sine (frequency, its simulation time, gain and phase)."""
    freqs: list[float] = []
    gains: list[float] = []
    phases: list[float] = []

    def point(f_hz: float) -> str:
        started = time.perf_counter()
        value, reason = _sine_point(rig, output, amplitude, f_hz, dc, settle)
        took = time.perf_counter() - started
        what = f"sine ±{amplitude * 1e3:g} mm at {f_hz:.4g} Hz ({took:.1f} s)"
        if value is None:
            progress.note(f"{what}: failed: {reason}")
            return reason
        progress.note(f"{what}: {output} {value[0]:+.2f} dB, {value[1]:+.1f}°")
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
    settle: float | Settle,
    linear_flow_per_fca: float,
) -> Check:
    periods = 4
    waves = {
        f"{fca}.x_i": Waveform(0.0, k * amplitude, f_hz)
        for fca, k in zip(("F", "L", "R"), pattern, strict=True)
        if k
    }
    result, _ = _settled_run(rig, settle, f_hz, periods, waves, rig.fca_names)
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
        {"time": result.time, "P_S": result["P_S"], "Q_demand": result["Q_demand"]},
    )


def _step(rig: Rig, design: Design, amplitude: float, step: Usage | None) -> Check:
    result = rig.run(
        1.0, {"F.x_i": Waveform(step=amplitude, step_time=STEP_TIME_S, step_rate=STEP_RATE)}
    )
    if not result.ok:
        return Check("step", False, False, f"simulation failed: {result.reason}")
    usage = usage_peaks(result, rig, names=("F",))
    numbers = _usage_numbers(usage)
    linear = {}
    if step is not None:
        linear = {
            "peak_spool_opening_mm": step.peaks.get("x_v", math.nan) * 1e3,
            "peak_flow_demand_l_per_min": step.peak_flow_l_per_min,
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


def _load(rig: Rig, design: Design, f_hz: float, settle: Settle) -> Check:
    periods = 4
    waves = {"F.F_ext": Waveform(-5e3, -1e3, f_hz)}
    loop = settle._loop()
    result, settle = _settled_run(rig, settle, f_hz, periods, waves, ("F",))
    if not result.ok:
        return Check(
            "load", False, False, f"under the 5 kN static load, simulation failed: {result.reason}"
        )
    h = response(result.time, result["F.x_p"], result.inputs["F.F_ext"], f_hz, settle_s=settle)
    stiffness = load_metrics(design, frequencies_hz=(f_hz,), ss=loop.ss)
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


def _linear_gains(loop: _Loop, output: str, dc: float, freqs) -> tuple[float, ...]:
    a, b, c, d = loop.ss.channel(output, "x_i")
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


@dataclass(frozen=True)
class Settle:
    """A sine test's settle: :func:`transient_settle` at its frequency while the run stays
    linear, ``fallback_s`` (:func:`settle_time`'s slowest-mode rule) for a run that saturates
    the spool, whose slow transient the linear loop does not predict (measured at 1.2 × the
    bandwidth at 1 cm: 54° off after 0.5 s, 0.5° after 3 s)."""

    design: Design
    input_name: str
    outputs: tuple[str, ...]
    periods: int
    fallback_s: float
    loop: _Loop | None = field(default=None, repr=False, compare=False)
    """The design's decomposition (one per verification; the settle of each frequency is then
    computed once for every amplitude)."""

    def _loop(self) -> _Loop:
        return self.loop if self.loop is not None else _Loop(self.design)

    def __call__(self, f_hz: float) -> float:
        loop = self._loop()
        key = (self.input_name, self.outputs, self.periods, float(f_hz))
        if key not in loop.settles:
            loop.settles[key] = transient_settle(
                self.design, self.input_name, self.outputs, (f_hz,), self.periods, loop=loop
            )
        return min(loop.settles[key], self.fallback_s)

    def linear_spool_m(self, waves: dict[str, Waveform]) -> float:
        """The linear loop's peak spool opening [m] for the largest of ``waves`` on the
        settle's input (``|offset·G(0)| + |amplitude·G(jω)|``): a run that will saturate is
        given the fallback at once instead of after a wasted short run."""
        loop = self._loop()
        peak = 0.0
        for name, wave in waves.items():
            if name.rsplit(".", 1)[-1] != self.input_name:
                continue
            g = loop.gain("x_v", self.input_name, np.array([0.0, wave.frequency_hz]))
            peak = max(peak, abs(wave.offset) * g[0] + abs(wave.amplitude) * g[1])
        return float(peak)


def _saturates(result, rig: Rig, names: tuple[str, ...]) -> bool:
    limit = 0.999 * rig.params.valve_max_opening
    return any(float(np.abs(result[f"{n}.x_v"]).max()) >= limit for n in names)


def _settled_run(rig: Rig, settle, f_hz: float, periods: int, waves, names: tuple[str, ...]):
    """``rig.run`` over settle + ``periods`` cycles; a :class:`Settle` run that saturates the
    spool is run again with its fallback. Returns (run, settle used)."""
    first = settle(f_hz) if callable(settle) else settle
    limit = 0.9 * rig.params.valve_max_opening
    if isinstance(settle, Settle) and settle.linear_spool_m(waves) >= limit:
        first = settle.fallback_s  # the linear loop already says it saturates
    result = rig.run(first + periods / f_hz, waves)
    if isinstance(settle, Settle) and result.ok and first < settle.fallback_s:
        if _saturates(result, rig, names):
            first = settle.fallback_s
            result = rig.run(first + periods / f_hz, waves)
    return result, first


def verify_design(
    design: Design,
    *,
    amplitude_m: float = 0.01,
    rig_params: RigParameters | None = None,
    quick: bool = False,
    progress: Progress = SILENT,
) -> Verification:
    """Every check of ``design`` on the rig (see the module docstring).

    ``quick`` (the study report's): the large-signal response at the study's amplitude only and
    on :data:`SMALL_SWEEP_RATIOS` (its peak is then the largest gain near the bandwidth).
    ``progress`` hears one line per sine of the sweeps and per check (its time and verdict);
    silent by default (the Python API).
    """
    started = time.perf_counter()
    rig_params = rig_params or RigParameters.thesis()
    loop = _Loop(design)
    ev = _linear(design, loop, amplitude_m)
    output = design.rotor_output
    if not ev.stable:
        check = Check("linear", True, False, "the linear loop is unstable; nothing to verify")
        return Verification(amplitude_m, math.nan, math.nan, (), (check,))
    f_lin, dc = ev.bandwidth_hz, ev.dc_gain
    one, three = _rigs(design, rig_params, ev.poles)
    fallback = settle_time(ev.poles)
    settle = Settle(design, "x_i", USAGE_OUTPUTS, SWEEP_PERIODS, fallback, loop)
    ratios = AMPLITUDE_RATIOS[:1] if quick else AMPLITUDE_RATIOS
    progress.note(
        f"verify: linear {output} bandwidth {f_lin:.4g} Hz; sine sweeps at "
        + ", ".join(f"±{r * amplitude_m * 1e3:g} mm" for r in ratios)
        + ", then the collective, cyclic, step and load checks"
    )
    sweeps = tuple(
        large_signal(
            one,
            output,
            ratio * amplitude_m,
            f_lin,
            dc,
            settle,
            SWEEP_RATIOS if ratio == 1.0 and not quick else SMALL_SWEEP_RATIOS,
            progress,
        )
        for ratio in ratios
    )
    responses = tuple(
        dataclasses.replace(r, linear_gains_db=_linear_gains(loop, output, dc, r.frequencies_hz))
        for r in sweeps
    )
    checks: list[Check] = []

    def checked(make: Callable[[], Check]) -> None:
        began = time.perf_counter()
        check = make()
        mark = "PASS" if check.passed else ("FAIL" if check.ok else "FAILED RUN")
        took = time.perf_counter() - began
        progress.note(f"check {check.name} ({took:.1f} s): {mark}, {check.verdict}")
        checks.append(check)

    big = responses[0]
    if big.reason:
        checked(lambda: Check("bandwidth", False, False, f"simulation failed: {big.reason}"))
    else:
        checked(lambda: _bandwidth_check(big, amplitude_m, f_lin, big.linear_peak_db))
    per_fca = ev.sine.peak_flow_l_per_min if ev.sine else math.nan
    shared = Settle(design, "x_i", USAGE_OUTPUTS, 4, fallback, loop)
    for name, pattern in (("collective", (1, 1, 1)), ("cyclic", (0, 1, -1))):
        checked(
            lambda name=name, pattern=pattern: _shared_sine(
                name, three, pattern, amplitude_m, f_lin, shared, per_fca
            )
        )
    checked(lambda: _step(one, design, amplitude_m, ev.step))
    checked(lambda: _load(one, design, f_lin, Settle(design, "F_ext", ("x_p",), 4, fallback, loop)))
    return Verification(
        amplitude_m,
        f_lin,
        ev.peak_db,
        responses,
        tuple(checks),
        time.perf_counter() - started,
    )


def accept_design(
    design: Design,
    *,
    amplitude_m: float = 0.01,
    bandwidth_ratio_min: float | None = None,
    supply_pressure_min_pa: float | None = None,
    rig_params: RigParameters | None = None,
) -> dict:
    """A study's nonlinear acceptance of one candidate: ``passed`` and one row per criterion.

    - ``bandwidth_ratio_min``: the rotor output's large-signal −3 dB bandwidth at
      ``amplitude_m`` (sine tests at :data:`SMALL_SWEEP_RATIOS` × the linear bandwidth, plus
      the bracket's refinement) at least this multiple of the small-signal (linear) one; a
      response still above −3 dB at 1.2 × passes;
    - ``supply_pressure_min_pa``: the minimum supply pressure of the collective sine
      (``amplitude_m`` on all three FCAs at the linear bandwidth, one pump) at least this.

    A failed simulation rejects the candidate with its reason.
    """
    rig_params = rig_params or RigParameters.thesis()
    loop = _Loop(design)
    ev = _linear(design, loop, amplitude_m)
    rows: list[dict] = []
    if not ev.stable:
        rows.append(_row("linear", math.nan, None, False, "the linear loop is unstable"))
        return {"passed": False, "checks": rows}
    f_lin = ev.bandwidth_hz
    one, three = _rigs(design, rig_params, ev.poles)
    fallback = settle_time(ev.poles)
    settle = Settle(design, "x_i", USAGE_OUTPUTS, SWEEP_PERIODS, fallback, loop)
    if bandwidth_ratio_min is not None:
        big = large_signal(
            one, design.rotor_output, amplitude_m, f_lin, ev.dc_gain, settle,
            SMALL_SWEEP_RATIOS,
        )  # fmt: skip
        if big.reason:
            rows.append(_row("bandwidth_ratio", math.nan, bandwidth_ratio_min, False, big.reason))
        else:
            check = _bandwidth_check(big, amplitude_m, f_lin, big.peak_db)
            if math.isnan(big.bandwidth_hz):  # not bracketed: above or below the sweep
                ratio = math.inf if check.passed else 0.0
            else:
                ratio = big.bandwidth_hz / f_lin
            rows.append(
                _row(
                    "bandwidth_ratio",
                    ratio,
                    bandwidth_ratio_min,
                    ratio >= bandwidth_ratio_min,
                    f"large-signal bandwidth at {amplitude_m * 100:g} cm / linear {f_lin:.4g} Hz"
                    f" = {ratio:.3f} (at least {bandwidth_ratio_min:g})",
                )
            )
    if supply_pressure_min_pa is not None:
        per_fca = ev.sine.peak_flow_l_per_min if ev.sine else math.nan
        shared = Settle(design, "x_i", USAGE_OUTPUTS, 4, fallback, loop)
        check = _shared_sine("collective", three, (1, 1, 1), amplitude_m, f_lin, shared, per_fca)
        if not check.ok:
            rows.append(_row("collective_supply_pressure_mpa", math.nan,
                             supply_pressure_min_pa / 1e6, False, check.verdict))  # fmt: skip
        else:
            p_min = check.numbers["min_supply_pressure_mpa"]
            bound = supply_pressure_min_pa / 1e6
            rows.append(
                _row(
                    "collective_supply_pressure_mpa",
                    p_min,
                    bound,
                    p_min >= bound,
                    f"collective {amplitude_m * 100:g} cm sine at {f_lin:.4g} Hz: minimum supply "
                    f"pressure {p_min:.3f} MPa (at least {bound:g} MPa); peak demand "
                    f"{check.numbers['peak_flow_demand_l_per_min']:.1f} L/min",
                )
            )
    return {"passed": all(r["passed"] for r in rows), "checks": rows}


def _row(name: str, value: float, bound: float | None, passed: bool, why: str) -> dict:
    return {"criterion": name, "value": value, "min": bound, "passed": bool(passed), "why": why}
