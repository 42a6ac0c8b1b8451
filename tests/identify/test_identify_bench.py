"""The shipped bench identification: fitted on LOW_F, MID_F, HIGH_F; LOWMID_F, MIDHIGH_F held out.

The reference is an independent fit: scipy ``least_squares`` on the closed-loop linear model's
own state space (``linear_model("1mass")``, not the open-loop closure the identification uses)
times exp(−jωτ), on the same weighted residuals.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from swashlab.design.identify.run import identify
from swashlab.models import linear_model, thesis
from swashlab.models.bench import BENCH_SINE_TESTS

STUDY = Path(__file__).resolve().parents[2] / "studies" / "identify-bench.toml"
FIT = ("LOW_F", "MID_F", "HIGH_F")
VALIDATION = ("LOWMID_F", "MIDHIGH_F")


@pytest.fixture(scope="module")
def outcome():
    return identify(STUDY)


def _bode(k_ls, lever_b, delay_s, f_hz):
    ss = linear_model("1mass").numeric(thesis(layshaft_ratio=k_ls, lever_b=lever_b))
    g = ss.frequency_response(f_hz)[0, 0] / -1.5 * np.exp(-2j * np.pi * np.asarray(f_hz) * delay_s)
    return 20 * np.log10(np.abs(g)), -np.degrees(np.angle(g))


def test_data_split_is_the_issue_s(outcome):
    assert outcome.fit_data.names == FIT
    assert outcome.validation_data.names == VALIDATION
    for data in (outcome.fit_data, outcome.validation_data):
        for i, name in enumerate(data.names):
            assert data.frequency_hz[i] == BENCH_SINE_TESTS[name].frequency_hz
            assert data.phase_lag_deg[i] == BENCH_SINE_TESTS[name].measured_phase_lag_deg


def test_identified_model_fits_and_predicts_within_the_targets(outcome):
    best = outcome.best
    fit_err, val_err = best.fit_error, best.validation_error
    assert np.abs(fit_err[0]).max() < 0.3 and np.abs(fit_err[1]).max() < 2.0, fit_err
    assert np.abs(val_err[0]).max() < 0.5 and np.abs(val_err[1]).max() < 6.0, val_err
    # the default model misses HIGH_F by 2.05 dB / 15.68 deg (the issue's table)
    assert outcome.default_error_fit[0, 2] == pytest.approx(-2.05, abs=0.005)
    assert outcome.default_error_fit[1, 2] == pytest.approx(-15.68, abs=0.005)


def test_selected_fit_matches_an_independent_scipy_fit(outcome):
    best = outcome.best.fit
    assert best.structure.additions == ("delay",)
    f = [BENCH_SINE_TESTS[n].frequency_hz for n in FIT]
    amp = np.array([BENCH_SINE_TESTS[n].measured_amplitude_db for n in FIT])
    lag = np.array([BENCH_SINE_TESTS[n].measured_phase_lag_deg for n in FIT])

    def residual(z):
        a, g = _bode(z[0], z[1], z[2], f)
        return np.r_[(a - amp) / 0.1, (g - lag) / 1.0]

    ref = least_squares(residual, [0.2, 1.5, 0.01], xtol=1e-14, ftol=1e-14, gtol=1e-14)
    got = [best.values["layshaft_ratio"], best.values["lever_b"], best.values["delay_s"]]
    np.testing.assert_allclose(got, ref.x, rtol=1e-5)
    # K_v = 76 1/s: the loop is faster than the default's 39.8 1/s
    assert thesis(layshaft_ratio=got[0], lever_b=got[1]).velocity_gain == pytest.approx(
        76.0, abs=0.5
    )


def test_every_candidate_is_reported_with_its_criteria(outcome):
    labels = [c.fit.structure.label for c in outcome.candidates]
    assert labels == ["none", "delay", "pilot_lag", "pilot_lag2", "valve_lag", "delay+valve_lag"]
    for c in outcome.candidates:
        assert c.fit.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        assert np.isfinite(c.fit.aic) and np.isfinite(c.fit.bic)
        assert c.validation_rss is not None
    # selected by the validation error; the in-loop valve lag has the lowest AIC on the three
    # fitted points but misses MIDHIGH_F by more than 6 deg (reported, not hidden)
    valve = outcome.candidates[labels.index("valve_lag")]
    assert valve.fit.aic == min(c.fit.aic for c in outcome.candidates)
    assert abs(valve.validation_error[1, 1]) > 6.0
    assert outcome.best.validation_rss == min(c.validation_rss for c in outcome.candidates)


def test_the_shipped_identified_set_is_current(outcome):
    from swashlab.design.identify.record import datasheet_text
    from swashlab.models.parameter_files import read_parameter_file

    shipped = read_parameter_file(STUDY.parent / "data" / "identified-bench.toml")
    best = outcome.best.fit
    for name in ("layshaft_ratio", "lever_b"):
        assert shipped.entries[name].value == pytest.approx(best.values[name], rel=1e-9)
        assert shipped.entries[name].interval == pytest.approx(best.intervals[name], rel=1e-9)
    assert shipped.additions["delay_s"].value == pytest.approx(best.values["delay_s"], rel=1e-9)
    assert outcome.fit_data.sha256 in shipped.meta["source"]
    assert outcome.spec_sha256 in shipped.meta["identification"]
    assert (
        datasheet_text(outcome).splitlines()[2:]
        == ((STUDY.parent / "data" / "identified-bench.toml").read_text().splitlines()[3:])
    )
