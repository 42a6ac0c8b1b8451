"""All eleven bench tests of the thesis replayed on one rig, as records beside the bench values.

Sine tests print the thesis's measured amplitude and phase lag (3.1.4.2) beside the model's and
the error (model − bench); step tests print the swashplate angle beside the thesis's example
angles (3.2) where it gives one. A failed run is a row with its reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.errors import BadInput
from swashlab.models.kinematics import BENCH_STEP_TESTS
from swashlab.models.replay import Rig, SineReplay, StepReplay, replay_sine, replay_step

__all__ = ["ALL_TESTS", "replay", "sine_row", "step_row"]

ALL_TESTS = (*BENCH_STEP_TESTS, *BENCH_SINE_TESTS)


def replay(rig: Rig, names: Sequence[str] = ()) -> list[SineReplay | StepReplay]:
    """Replay ``names`` (default all eleven, steps first) on ``rig``."""
    names = tuple(names) or ALL_TESTS
    unknown = [n for n in names if n not in ALL_TESTS]
    if unknown:
        raise BadInput(f"test {unknown[0]}: unknown; expected one of {', '.join(ALL_TESTS)}")
    return [replay_sine(rig, n) if n in BENCH_SINE_TESTS else replay_step(rig, n) for n in names]


def _usage(usage) -> dict[str, float | bool]:
    if usage is None:
        return {}
    return {
        "peak_spool_opening_mm": usage.peak_spool_opening_m * 1e3,
        "peak_flow_demand_l_per_min": usage.peak_flow_l_per_min,
        "min_supply_pressure_mpa": usage.min_supply_pressure_pa / 1e6,
        "min_chamber_pressure_mpa": usage.min_chamber_pressure_pa / 1e6,
        "cavitation": usage.cavitation,
    }


def sine_row(r: SineReplay) -> dict:
    """One sine test as a flat record (dB, degrees, MPa, L/min)."""
    row = {
        "test": r.test.name,
        "frequency_hz": r.test.frequency_hz,
        "ok": r.ok,
        "reason": r.reason,
        "model_amplitude_db": r.amplitude_db,
        "bench_amplitude_db": r.test.measured_amplitude_db,
        "amplitude_error_db": r.amplitude_error_db,
        "model_phase_lag_deg": r.phase_lag_deg,
        "bench_phase_lag_deg": r.test.measured_phase_lag_deg,
        "phase_error_deg": r.phase_error_deg,
    }
    return {**row, **_usage(r.usage)}


def step_row(r: StepReplay) -> dict:
    """One step test as a flat record (mm, s, %, degrees, MPa, L/min)."""
    thesis = r.thesis_angle
    metrics = [m for m in r.fcas.values() if not math.isnan(m.rise_time_s)]
    row = {
        "test": r.name,
        "ok": r.ok,
        "reason": r.reason,
        "final_mm": {k: m.final_m * 1e3 for k, m in r.fcas.items()},
        "rise_time_s": max((m.rise_time_s for m in metrics), default=math.nan),
        "overshoot_pct": max((m.overshoot_pct for m in metrics), default=math.nan),
        "settling_time_s": max((m.settling_time_s for m in metrics), default=math.nan),
        "pitch_deg": r.pitch_deg,
        "roll_deg": r.roll_deg,
        "heave_mm": r.heave_m * 1e3,
        "thesis_angle": None if thesis is None else {"axis": thesis[0], "deg": thesis[1]},
        "angle_error_pct": r.angle_error_pct,
    }
    return {**row, **_usage(r.usage)}
