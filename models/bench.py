"""The thesis's bench sine tests (thesis 3.1.4.2) as simulation scenarios.

Each test drives one FCA's pilot input with a ±1 cm sine against the load actuator's 5 kN static
± 1 kN dynamic force (opposing extension). The thesis does not say at which frequency the
dynamic load oscillates; the scenarios use the pilot frequency (assumed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import PlantParameters
from .simulation import InputSignal, Simulation, simulate
from .system import SymbolicSystem

__all__ = ["BENCH_SINE_TESTS", "BenchSineTest", "SineFit", "fit_sine_response", "run_bench_test"]


@dataclass(frozen=True)
class BenchSineTest:
    """One bench sine test and what the thesis measured on the rig."""

    name: str
    frequency_hz: float
    measured_amplitude_db: float  # relative to the steady-state gain b/a
    measured_phase_lag_deg: float  # positive: the output lags
    pilot_amplitude_m: float = 0.01
    static_load_n: float = -5e3
    dynamic_load_n: float = -1e3
    source: str = "thesis 3.1.4.2"


BENCH_SINE_TESTS: dict[str, BenchSineTest] = {
    t.name: t
    for t in (
        BenchSineTest("LOW_F", 0.217, -0.05, 1.96, source="thesis 3.1.4.2.1"),
        BenchSineTest("LOWMID_F", 0.434, -0.11, 4.07, source="thesis 3.1.4.2.2"),
        BenchSineTest("MID_F", 0.868, -0.19, 7.51, source="thesis 3.1.4.2.3"),
        BenchSineTest("MIDHIGH_F", 3.472, -0.66, 37.89, source="thesis 3.1.4.2.4"),
        BenchSineTest("HIGH_F", 6.944, -1.28, 63.64, source="thesis 3.1.4.2.5"),
    )
}


@dataclass(frozen=True)
class SineFit:
    """Least-squares sine fit of an output against its sine input at the input frequency."""

    amplitude_ratio: float  # |output| / |input|
    phase_lag_deg: float  # lag of the output behind -input (the thesis's inverted sign)


def fit_sine_response(
    time: np.ndarray, signal: np.ndarray, frequency_hz: float, input_amplitude: float
) -> SineFit:
    """Fit ``offset + a·sin(ωt) + b·cos(ωt)`` and compare with ``-input_amplitude·sin(ωt)``."""
    w = 2 * np.pi * frequency_hz
    basis = np.column_stack([np.ones_like(time), np.sin(w * time), np.cos(w * time)])
    _, a, b = np.linalg.lstsq(basis, signal, rcond=None)[0]
    # output = R·sin(ωt + φ) with R = hypot(a, b), φ = atan2(b, a); reference -sin(ωt)
    phase = np.degrees(np.arctan2(-b, -a))
    return SineFit(float(np.hypot(a, b) / abs(input_amplitude)), float(-phase))


def run_bench_test(
    system: SymbolicSystem,
    params: PlantParameters,
    test: BenchSineTest,
    *,
    duration_s: float = 30.0,
    samples_per_second: float = 100.0,
) -> tuple[Simulation, SineFit]:
    """Simulate ``test`` from rest under its static load; fit the last half of the run."""
    time = np.linspace(0.0, duration_s, int(duration_s * samples_per_second) + 1)
    sim = simulate(
        system,
        params,
        time,
        {
            "x_i": InputSignal(0.0, test.pilot_amplitude_m, test.frequency_hz),
            "F_ext": InputSignal(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
        },
        initial_input={"F_ext": test.static_load_n},
    )
    settled = time >= 0.5 * duration_s
    fit = fit_sine_response(
        time[settled], sim["x_p"][settled], test.frequency_hz, test.pilot_amplitude_m
    )
    return sim, fit
