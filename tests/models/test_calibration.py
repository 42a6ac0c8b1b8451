"""The default calibration against the thesis's bench Bode points (studies/data)."""

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from swashlab.models import linear_model, thesis
from swashlab.models.bench import BENCH_SINE_TESTS

DATA = Path(__file__).resolve().parents[2] / "studies" / "data" / "bench_bode_fit.csv"


def _bench_points():
    with DATA.open() as handle:
        rows = [r for r in csv.reader(line for line in handle if not line.startswith("#"))]
    header, *values = rows
    return {r[0]: dict(zip(header[1:], map(float, r[1:]), strict=True)) for r in values}


def _relative_response(kind, params, f_hz, delay_s=0.0):
    ss = linear_model(kind).numeric(params)
    a, b, c, d = ss.channel("x_p", "x_i")
    n = a.shape[0]
    g = np.array([c @ np.linalg.solve(2j * np.pi * f * np.eye(n) - a, b) + d for f in f_hz])
    g = g / ss.dc_gain()[0, 0] * np.exp(-2j * np.pi * np.asarray(f_hz) * delay_s)
    return 20 * np.log10(np.abs(g)), -np.degrees(np.angle(g))


def test_bench_file_matches_the_thesis_text():
    points = _bench_points()
    for name, row in points.items():
        test = BENCH_SINE_TESTS[name]
        assert row["frequency_hz"] == test.frequency_hz
        assert row["amplitude_db"] == test.measured_amplitude_db
        assert row["phase_lag_deg"] == test.measured_phase_lag_deg


def test_layshaft_ratio_reproduces_the_low_f_phase_lag():
    # K_ls is derived from LOW_F through the first-order law atan(omega/K_v); on the 1-mass
    # model the hydraulic mode adds 2·zeta·omega/omega_h ≈ 0.02° at 0.217 Hz, hence 0.05°.
    low = _bench_points()["LOW_F"]
    _, lag = _relative_response("1mass", thesis(), [low["frequency_hz"]])
    assert lag[0] == pytest.approx(low["phase_lag_deg"], abs=0.05)


def test_high_f_needs_extra_lag_the_physical_model_lacks():
    # With no extra lag the model cannot reach the bench's HIGH_F point: it is 2.05 dB too low
    # in amplitude and 15.7° short in phase at once. A pure delay of ~13 ms with a refitted K_ls
    # fits all three points (design notes §2) — it is reported, not built into the model
    # (`swashlab identify studies/identify-bench.toml` fits it with intervals).
    points = _bench_points()
    f = [points[k]["frequency_hz"] for k in ("LOW_F", "MID_F", "HIGH_F")]
    amp_meas = np.array([points[k]["amplitude_db"] for k in ("LOW_F", "MID_F", "HIGH_F")])
    lag_meas = np.array([points[k]["phase_lag_deg"] for k in ("LOW_F", "MID_F", "HIGH_F")])
    amp, lag = _relative_response("1mass", thesis(), f)
    assert amp[2] < amp_meas[2] - 1.0 and lag[2] < lag_meas[2] - 10.0

    def residual(z):
        a, g = _relative_response("1mass", thesis(layshaft_ratio=z[0]), f, delay_s=z[1])
        return np.r_[(a - amp_meas) / 0.2, (g - lag_meas) / 2.0]

    fit = least_squares(residual, [0.2, 0.01], bounds=([0.05, 0.0], [1.0, 0.05]))
    k_ls, delay = fit.x
    assert 0.010 < delay < 0.016, delay
    a, g = _relative_response("1mass", thesis(layshaft_ratio=k_ls), f, delay_s=delay)
    assert np.max(np.abs(g - lag_meas)) < 1.5
    assert np.max(np.abs(a - amp_meas)) < 0.2
