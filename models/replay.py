"""The thesis's bench tests replayed on the nonlinear rig (thesis 3.1.3, tables 3.7 and 3.8).

Step tests (table 3.7): every FCA's input point follows eq. 3.1 (with its parenthesis restored,
see :class:`~swashlab.models.runs.Waveform`) to the table's x_i, with t_d = t_step = 0.3 s. Sine
tests (table 3.8): the Forward FCA's input point follows ±1 cm at the test frequency for the
table's t_sin while the Left and Right FCAs hold still; the thesis tested one FCA (3.1.4.2).
Every FCA carries its load actuator's 5 kN static ± 1 kN dynamic force opposing extension
(F_ext = −5 kN − 1 kN·sin). The thesis gives no frequency for the dynamic load: the sine tests
use the pilot frequency (as :mod:`.bench`), the step tests 2 Hz (assumed).

Bench FCA: the 1-mass model by default, the bench's FCA drives a force-controlled load actuator
and no rotor (thesis 3.1.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .bench import BENCH_SINE_TESTS, BenchSineTest
from .extraction import response
from .kinematics import BENCH_STEP_TESTS, DEFAULT_GEOMETRY, swashplate_attitude
from .parameters import PlantParameters
from .plants import PlantKind, nonlinear_model
from .rig import FCA_NAMES, RigParameters, build_rig
from .runs import MAX_ORDER, Run, Waveform, run, start_state
from .system import SymbolicSystem
from .units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "SINE_DURATIONS_S",
    "STEP_LOAD_FREQUENCY_HZ",
    "STEP_TIME_S",
    "THESIS_ANGLES_DEG",
    "Rig",
    "SineReplay",
    "StepMetrics",
    "StepReplay",
    "UsagePeaks",
    "replay_sine",
    "replay_step",
    "sine_response",
    "step_metrics",
    "usage_peaks",
]

STEP_TIME_S = 0.3  # thesis table 3.7: t_step, the t_d of eq. 3.1
STEP_DURATION_S = 1.5  # the loop settles within 0.2 s of t_d; the last 0.5 s is one load cycle
STEP_LOAD_FREQUENCY_HZ = 2.0  # assumed: the thesis gives none
STATIC_LOAD_N = -5e3  # thesis 3.1.4.1: 5 kN static, opposing extension
DYNAMIC_LOAD_N = -1e3  # thesis 3.1.4.1: ±1 kN dynamic
SINE_DURATIONS_S = {
    "LOW_F": 30.0,
    "LOWMID_F": 30.0,
    "MID_F": 30.0,
    "MIDHIGH_F": 10.0,
    "HIGH_F": 5.0,
}
"""t_sin of thesis table 3.8 [s]."""

THESIS_ANGLES_DEG = {
    "FWD_CYC": ("pitch", 4.95),
    "AFT_CYC": ("pitch", -4.95),
    "LEFT_CYC": ("roll", -2.86),
    "RIGHT_CYC": ("roll", 2.86),
}
"""Swashplate angles the thesis gives for its step examples (3.2; signs of kinematics.py)."""


@dataclass
class Rig:
    """One rig: three nonlinear FCAs of ``kind`` (or any FCA system) on the table-3.5 pump.

    ``fca`` overrides the FCA model (a controlled FCA from the design layer); ``extra`` are the
    values of its parameters beyond the plant datasheet (controller values); ``max_order`` caps
    the integrator's BDF order (:func:`~swashlab.models.runs.bdf_max_order`).
    """

    params: PlantParameters
    rig_params: RigParameters = field(default_factory=RigParameters.thesis)
    kind: PlantKind = "1mass"
    fca: SymbolicSystem | None = None
    extra: tuple[float, ...] = ()
    fca_names: tuple[str, ...] = FCA_NAMES
    max_order: int = MAX_ORDER

    def __post_init__(self) -> None:
        fca = self.fca if self.fca is not None else nonlinear_model(self.kind)
        self.system = _rig_system(fca, self.fca_names)
        self.vector = np.r_[self.params.vector(), self.extra, self.rig_params.vector()]
        self.guess = start_state(
            self.system,
            self.vector,
            self.rig_params.pump_zero_flow_pressure,
            self.params.tank_pressure,
        )

    def check(self) -> str:
        """Why this rig cannot be simulated, or "" (a chamber volume must stay positive)."""
        p = self.params
        if p.chamber_volume <= p.piston_area * p.piston_half_stroke:
            return (
                f"chamber volume {p.chamber_volume:.3g} m³ is not positive at the end stop "
                f"(piston_area·piston_half_stroke = {p.piston_area * p.piston_half_stroke:.3g} m³)"
            )
        return ""

    def run(self, duration_s: float, waveforms: dict[str, Waveform]) -> Run:
        reason = self.check()
        if reason:
            return Run(self.system.name, False, reason)
        return run(
            self.system,
            self.vector,
            duration_s,
            waveforms,
            guess=self.guess,
            max_order=self.max_order,
        )

    def loads(self, frequency_hz: float, names=FCA_NAMES) -> dict[str, Waveform]:
        """Every FCA's load actuator: 5 kN static ± 1 kN dynamic at ``frequency_hz``."""
        return {f"{n}.F_ext": Waveform(STATIC_LOAD_N, DYNAMIC_LOAD_N, frequency_hz) for n in names}


_RIGS: dict[tuple[int, tuple[str, ...]], tuple[SymbolicSystem, SymbolicSystem]] = {}


def _rig_system(fca: SymbolicSystem, names: tuple[str, ...]) -> SymbolicSystem:
    """The rig of ``fca``, built once per FCA model (the entry keeps ``fca`` alive)."""
    key = (id(fca), tuple(names))
    if key not in _RIGS:
        _RIGS[key] = (fca, build_rig(fca, names))
    return _RIGS[key][1]


@dataclass(frozen=True)
class UsagePeaks:
    """Hardware figures of one run [SI]: peaks, minima and whether a chamber cavitated."""

    peak_spool_opening_m: float
    peak_flow_demand_m3s: float
    min_supply_pressure_pa: float
    min_chamber_pressure_pa: float
    cavitation: bool
    spool_saturated_fraction: float

    @property
    def peak_flow_l_per_min(self) -> float:
        return self.peak_flow_demand_m3s * M3_PER_S_TO_L_PER_MIN


def usage_peaks(result: Run, rig: Rig, names: tuple[str, ...] | None = None) -> UsagePeaks:
    """Peak spool opening, flow demand, minimum pressures of ``result`` (default all FCAs)."""
    names = rig.fca_names if names is None else names
    limit = rig.params.valve_max_opening
    spool = np.array([np.abs(result[f"{n}.x_v"]) for n in names])
    chambers = np.array([result[f"{n}.P_{c}"] for n in names for c in "AB"])
    floor = rig.rig_params.cavitation_pressure
    return UsagePeaks(
        peak_spool_opening_m=float(spool.max()),
        peak_flow_demand_m3s=float(result["Q_demand"].max()),
        min_supply_pressure_pa=float(result["P_S"].min()),
        min_chamber_pressure_pa=float(chambers.min()),
        cavitation=bool(chambers.min() <= floor * 1.5),
        spool_saturated_fraction=float(np.mean(np.any(spool >= 0.999 * limit, axis=0))),
    )


@dataclass(frozen=True)
class SineReplay:
    """One replayed sine test beside the bench's numbers (errors are model − bench)."""

    test: BenchSineTest
    ok: bool
    reason: str = ""
    amplitude_db: float = math.nan
    phase_lag_deg: float = math.nan
    usage: UsagePeaks | None = None
    run: Run | None = field(default=None, repr=False)

    @property
    def amplitude_error_db(self) -> float:
        return self.amplitude_db - self.test.measured_amplitude_db

    @property
    def phase_error_deg(self) -> float:
        return self.phase_lag_deg - self.test.measured_phase_lag_deg


def sine_response(result: Run, name: str, frequency_hz: float, lever_ratio: float):
    """(amplitude re b/a [dB], phase lag behind −x_i [deg]) of FCA ``name``'s x_p."""
    settle = 0.5 * float(result.time[-1])
    h = response(
        result.time,
        result[f"{name}.x_p"],
        result.inputs[f"{name}.x_i"],
        frequency_hz,
        settle_s=settle,
    )
    amplitude_db = 20 * math.log10(abs(h) / lever_ratio)
    lag = -math.degrees(np.angle(-h))
    return amplitude_db, lag


def replay_sine(
    rig: Rig, name: str, *, amplitude_m: float | None = None, loaded: bool = True
) -> SineReplay:
    """Replay bench sine test ``name`` (table 3.8) on ``rig``."""
    test = BENCH_SINE_TESTS[name]
    amp = test.pilot_amplitude_m if amplitude_m is None else amplitude_m
    waves = rig.loads(test.frequency_hz) if loaded else {}
    waves["F.x_i"] = Waveform(0.0, amp, test.frequency_hz)
    result = rig.run(SINE_DURATIONS_S[name], waves)
    if not result.ok:
        return SineReplay(test, False, result.reason)
    ratio = rig.params.lever_b / rig.params.lever_a
    db, lag = sine_response(result, "F", test.frequency_hz, ratio)
    return SineReplay(test, True, "", db, lag, usage_peaks(result, rig), result)


@dataclass(frozen=True)
class StepMetrics:
    """Step response of one FCA's cylinder: 10–90 % rise, overshoot, 2 % settling after t_d."""

    final_m: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float


def step_metrics(
    time: np.ndarray, x: np.ndarray, t0: float, commanded_m: float, final_m: float
) -> StepMetrics:
    """Metrics of ``x`` stepping at ``t0`` to ``final_m``; NaN when nothing was commanded."""
    start = float(x[0])
    delta = final_m - start
    if commanded_m == 0 or abs(delta) < 1e-9:
        return StepMetrics(final_m, math.nan, math.nan, math.nan)
    s = (x - start) / delta
    after = time >= t0 - 0.2  # eq. 3.1 starts rising ~0.1 s before t_d
    t, s = time[after], s[after]
    t10 = t[np.argmax(s >= 0.1)]
    t90 = t[np.argmax(s >= 0.9)]
    outside = np.nonzero(np.abs(s - 1.0) > 0.02)[0]
    settle = float(t[outside[-1]] - t0) if outside.size else 0.0
    return StepMetrics(final_m, float(t90 - t10), float(max(0.0, s.max() - 1.0) * 100), settle)


@dataclass(frozen=True)
class StepReplay:
    """One replayed step test: per-FCA metrics, the swashplate angles, the thesis's angle."""

    name: str
    ok: bool
    reason: str = ""
    fcas: dict[str, StepMetrics] = field(default_factory=dict)
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    heave_m: float = math.nan
    usage: UsagePeaks | None = None
    run: Run | None = field(default=None, repr=False)

    @property
    def thesis_angle(self) -> tuple[str, float] | None:
        return THESIS_ANGLES_DEG.get(self.name)

    @property
    def angle_error_pct(self) -> float:
        ref = self.thesis_angle
        if ref is None or not self.ok:
            return math.nan
        value = self.pitch_deg if ref[0] == "pitch" else self.roll_deg
        return 100.0 * (value - ref[1]) / abs(ref[1])


def replay_step(rig: Rig, name: str) -> StepReplay:
    """Replay bench step test ``name`` (table 3.7) on ``rig``."""
    targets = BENCH_STEP_TESTS[name]
    waves = rig.loads(STEP_LOAD_FREQUENCY_HZ)
    for fca, x_i in zip(FCA_NAMES, targets, strict=True):
        waves[f"{fca}.x_i"] = Waveform(step=x_i, step_time=STEP_TIME_S)
    result = rig.run(STEP_DURATION_S, waves)
    if not result.ok:
        return StepReplay(name, False, result.reason)
    # steady state: mean over the last whole cycle of the dynamic load
    last = result.time >= result.time[-1] - 1.0 / STEP_LOAD_FREQUENCY_HZ
    finals = [float(result[f"{n}.x_p"][last].mean()) for n in FCA_NAMES]
    ratio = rig.params.lever_b / rig.params.lever_a
    fcas = {
        n: step_metrics(result.time, result[f"{n}.x_p"], STEP_TIME_S, -ratio * x_i, final)
        for n, x_i, final in zip(FCA_NAMES, targets, finals, strict=True)
    }
    att = swashplate_attitude(np.array(finals), DEFAULT_GEOMETRY)
    return StepReplay(
        name,
        True,
        "",
        fcas,
        float(att.pitch_deg),
        float(att.roll_deg),
        float(att.heave_m),
        usage_peaks(result, rig),
        result,
    )
