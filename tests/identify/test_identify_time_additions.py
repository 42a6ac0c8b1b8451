"""Time-domain forms of the model additions (Padé delay, PIA lag, measurement lag, in-loop
valve lag) against their exact frequency-domain forms, their recovery from a noisy nonlinear
log with multi-start, and the candidate selection of a log identification file."""

import json
import re

import numpy as np
import pytest

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.response import Structure, plant_free
from swashlab.design.identify.time_domain import PADE_ORDER, TimeProblem
from swashlab.models import thesis

BASE = thesis()
RATE_HZ = 1000.0


def _sine_response(problem, theta, frequency_hz, cycles_settle=6, cycles_fit=4):
    """(amplitude [dB], phase lag [deg]) of x_p/x_i, fitted over whole cycles after settling."""
    period = 1.0 / frequency_hz
    t = np.arange(round((cycles_settle + cycles_fit) * period * RATE_HZ) + 1) / RATE_HZ
    x_i = 1e-3 * np.sin(2 * np.pi * frequency_hz * t)
    sim = problem.with_samples(t.size) if problem.samples != t.size else problem
    y = sim.simulate(theta, x_i, np.zeros(t.size))
    keep = t >= cycles_settle * period
    basis = np.c_[
        np.sin(2 * np.pi * frequency_hz * t[keep]),
        np.cos(2 * np.pi * frequency_hz * t[keep]),
        np.ones(keep.sum()),
    ]
    a, b, _ = np.linalg.lstsq(basis, y[keep], rcond=None)[0]
    ratio = (a + 1j * b) / 1e-3
    return 20 * np.log10(abs(ratio)), -np.degrees(np.angle(ratio))


CASES = {
    "delay": {"delay_s": 0.013},
    "pilot_lag": {"pilot_lag_s": 0.008},
    "pilot_lag2": {"pilot_frequency_hz": 25.0, "pilot_damping": 0.6},
    "measurement_lag": {"measurement_lag_s": 0.006},
    "valve_lag": {"valve_lag_s": 0.01},
}


@pytest.mark.parametrize("addition", sorted(CASES))
def test_time_form_of_an_addition_matches_its_frequency_response(addition):
    # what the addition changes in amplitude and phase at 4 Hz, simulated in the time domain
    # on the linear model (RK4 at 1 ms), against the exact frequency response of the fit
    values = CASES[addition]
    free = ADDITIONS[addition].parameters
    theta = np.array([p.to_theta(values[p.name]) for p in free])
    samples = 1 + round(10 / 4.0 * RATE_HZ)
    common = ("1mass", "linear", BASE)
    plain = TimeProblem(*common, (), 1 / RATE_HZ, samples, 1, compiled=False)
    added = TimeProblem(
        *common, free, 1 / RATE_HZ, samples, 1, additions=(addition,), compiled=False
    )
    amp0, lag0 = _sine_response(plain, np.zeros(0), 4.0)
    amp1, lag1 = _sine_response(added, theta, 4.0)
    exact = Structure("1mass", BASE, free, (addition,)).bode(theta, [4.0])
    none = Structure("1mass", BASE, (), ()).bode(np.zeros(0), [4.0])
    d_amp, d_lag = exact[0][0] - none[0][0], exact[1][0] - none[1][0]
    assert abs(d_lag) > 3.0  # the addition matters at 4 Hz
    # Padé [2/2] phase error at ωτ = 0.33 rad is 1e-4°; RK4 at 1 ms adds ~0.05°
    assert amp1 - amp0 == pytest.approx(d_amp, abs=0.02)
    assert lag1 - lag0 == pytest.approx(d_lag, abs=0.15)


def test_pade_order_is_stated():
    assert PADE_ORDER == 2


def _step_chirp(samples):
    t = np.arange(samples) / RATE_HZ
    step = 0.01 * 0.5 * (1 + np.tanh(60 * (t - 0.04))) * (t < 0.25)
    chirp_t = np.clip(t - 0.25, 0.0, None)
    chirp = 0.003 * np.sin(2 * np.pi * (3.0 + 20.0 * chirp_t) * chirp_t) * (t >= 0.25)
    return t, step + chirp, np.full(t.size, -5e3)


def test_delay_recovered_from_a_nonlinear_log_with_multistart():
    # K_ls, b and a 12 ms Padé delay from a 0.5 s log of the nonlinear model (20 µm noise),
    # three starts; the truth is inside the 95 % intervals and every start's status reported
    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, BASE),
        plant_free("lever_b", 1.3, 1.7, None, True, BASE),
        ADDITIONS["delay"].parameters[0],
    )
    truth = {"layshaft_ratio": 0.27, "lever_b": 1.48, "delay_s": 0.012}
    t, x_i, f_ext = _step_chirp(501)
    problem = TimeProblem(
        "1mass", "nonlinear", BASE, free, 1 / RATE_HZ, t.size, 25, additions=("delay",)
    )
    theta_true = np.array([p.to_theta(truth[p.name]) for p in problem.free])
    x_p = problem.simulate(theta_true, x_i, f_ext)
    x_p = x_p + 2e-5 * np.random.default_rng(5).standard_normal(t.size)
    fit = problem.fit(x_i, f_ext, x_p, 2e-5, starts=3, seed=1)
    assert len(fit.start_statuses) == 3
    assert fit.status == "Solve_Succeeded"
    assert fit.starts_at_best >= 2, fit.start_statuses
    for name, value in truth.items():
        low, high = fit.intervals[name]
        assert low <= value <= high, (name, low, high)
    assert fit.intervals["delay_s"][1] - fit.intervals["delay_s"][0] < 2e-3


def test_a_log_file_selects_the_delay_by_validation_and_aic(tmp_path, capsys):
    # data with an 11 ms delay; candidates none and delay; a separate validation log
    from swashlab.design.cli import main

    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, BASE),
        ADDITIONS["delay"].parameters[0],
    )
    rng = np.random.default_rng(11)
    for name, samples, shift in (("fit", 401, 0.0), ("val", 301, 1.0)):
        t, x_i, f_ext = _step_chirp(samples)
        x_i = x_i * (1 - 0.4 * shift)
        problem = TimeProblem(
            "1mass",
            "nonlinear",
            BASE,
            free,
            1 / RATE_HZ,
            t.size,
            25,
            additions=("delay",),
            compiled=False,
        )
        theta = [problem.free[0].to_theta(0.3), problem.free[1].to_theta(0.011)]
        x_p = problem.simulate(np.array(theta), x_i, f_ext)
        x_p = x_p + 2e-5 * rng.standard_normal(t.size)
        rows = "\n".join(
            f"{a:.6f},{b * 1e3:.9f},{c * 1e3:.9f},{d:.3f}"
            for a, b, c, d in zip(t, x_i, x_p, f_ext, strict=True)
        )
        (tmp_path / f"{name}.csv").write_text("t_s,x_i_mm,x_p_mm,F_ext_n\n" + rows + "\n")
    (tmp_path / "id.toml").write_text(
        '[identify]\nname = "log"\nseed = 1\nstarts = 2\n'
        '[model]\nkind = "1mass"\nhydraulics = "nonlinear"\n'
        '[data]\nlog = "fit.csv"\nvalidation = "val.csv"\nsigma_position_m = 2e-5\n'
        "interval = 25\n"
        '[additions]\ncandidates = ["none", "delay"]\n'
        '[[free]]\nname = "layshaft_ratio"\nlow = 0.05\nhigh = 1.0\n'
    )
    out = tmp_path / "out"
    assert main(["identify", str(tmp_path / "id.toml"), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "selected by validation: delay" in text
    # progress on stderr: each candidate, each IPOPT start with its status and iterations
    err = captured.err
    assert "identify: candidate 2 of 2: delay (2 free parameters, 2 starts)" in err
    for label in ("none", "delay"):
        for i in (1, 2):
            assert re.search(rf"identify {label}: ipopt start {i} of 2: \w+, \d+ iterations", err)
    assert re.search(r"identify delay: Solve_Succeeded, AIC \S+, BIC \S+, validation RMS", err)
    record = json.loads((out / "record.json").read_text())
    by_label = {c["structure"]: c for c in record["candidates"]}
    assert list(by_label) == ["none", "delay"]
    assert record["selected"] == "delay"
    assert by_label["delay"]["aic"] < by_label["none"]["aic"]
    assert by_label["delay"]["bic"] < by_label["none"]["bic"]
    assert by_label["delay"]["validation_rms_m"] < 0.5 * by_label["none"]["validation_rms_m"]
    assert all(len(c["start_statuses"]) == 2 for c in record["candidates"])
    low, high = by_label["delay"]["intervals_95"]["delay_s"]
    assert low <= 0.011 <= high
    assert "delay_s" in (out / "parameters.toml").read_text()
    # --json prints the same record: every time-domain candidate, not only the selected fit
    assert (
        main(["identify", str(tmp_path / "id.toml"), "--out", str(tmp_path / "j"), "--json"]) == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert [c["structure"] for c in printed["candidates"]] == ["none", "delay"]
    assert printed["selected"] == "delay"
    for mine, stored in zip(printed["candidates"], record["candidates"], strict=True):
        assert mine["aic"] == pytest.approx(stored["aic"], rel=1e-6)
        assert mine["validation_rms_m"] == pytest.approx(stored["validation_rms_m"], rel=1e-6)
