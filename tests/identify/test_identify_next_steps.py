"""``--next-tests`` with step tests: a step's Fisher information against an independent
python-control simulation (linear model, Padé delay from ``control.pade``) differenced in θ,
the greedy choice among sines and the step, and the command line printing the step with the
predicted intervals after it."""

import control
import numpy as np
import pytest

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.design_of_experiments import (
    StepTest,
    next_tests,
    step_information,
)
from swashlab.design.identify.fit import BodeProblem, pack
from swashlab.design.identify.response import Structure, plant_free
from swashlab.models import linear_model, thesis

BASE = thesis()


@pytest.fixture(scope="module")
def fit():
    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, BASE),
        ADDITIONS["delay"].parameters[0],
    )
    structure = Structure("1mass", BASE, free, ("delay",))
    data = pack([-0.05, -0.19, -1.28], [1.96, 7.51, 63.64], 0.1, 1.0)
    return BodeProblem(structure, np.array([0.217, 0.868, 6.944])).fit(data, starts=2)


def _control_step(theta, structure, amplitude, t):
    """x_p [m] of a step of ``amplitude`` through the Padé delay and the closed loop."""
    values = structure.values(theta)
    plant = linear_model("1mass").to_control(structure.plant(theta))
    loop = plant[plant.output_labels.index("x_p"), plant.input_labels.index("x_i")]
    num, den = control.pade(values["delay_s"], 2)
    series = control.series(control.tf2ss(control.tf(num, den)), loop)
    u = np.full(t.size, amplitude)
    u[0] = 0.0
    return control.forced_response(series, t, u).outputs.ravel()


def test_step_information_matches_a_python_control_reference(fit):
    step = StepTest(duration_s=0.5, rate_hz=1000.0, sigma_position_m=1e-5)
    info = step_information(fit, 0.01, step)
    t = np.arange(501) / 1000.0
    h = 1e-6
    cols = []
    for e in np.eye(fit.theta.size):
        up = _control_step(fit.theta + h * e, fit.structure, 0.01, t)
        down = _control_step(fit.theta - h * e, fit.structure, 0.01, t)
        cols.append((up - down)[1:] / (2 * h) / step.sigma_position_m)
    jac = np.array(cols).T
    # RK4 at 1 ms vs python-control's exact discretisation: within 0.5 % per entry
    np.testing.assert_allclose(info, jac.T @ jac, rtol=5e-3)


def test_the_greedy_choice_includes_the_step_and_shrinks_the_intervals(fit):
    step = StepTest(duration_s=0.5, rate_hz=1000.0, sigma_position_m=2e-4)
    sines_only = next_tests(fit, 1, (0.1, 7.0), 0.01, 0.1, 1.0, grid=20)[0]
    both = next_tests(fit, 2, (0.1, 7.0), 0.01, 0.1, 1.0, grid=20, step=step)
    s2 = fit.rss / (fit.n - fit.k)
    base = np.linalg.slogdet(fit.jtj / s2)[1]
    step_gain = np.linalg.slogdet(fit.jtj / s2 + step_information(fit, 0.01, step))[1] - base
    first = both[0]
    if step_gain > sines_only.log_det_gain:
        assert first.kind == "step" and first.log_det_gain == pytest.approx(step_gain)
    else:
        assert first.kind == "sine" and first.frequency_hz == sines_only.frequency_hz
    for name, (low, high) in first.intervals.items():
        before = fit.intervals[name]
        assert high - low < before[1] - before[0]
    for name, (low, high) in both[1].intervals.items():
        assert high - low <= first.intervals[name][1] - first.intervals[name][0] + 1e-15


def test_the_command_line_proposes_a_step_with_intervals(tmp_path, capsys):
    from pathlib import Path

    from swashlab.design.cli import main

    studies = Path(__file__).resolve().parents[2] / "studies"
    text = (studies / "identify-bench.toml").read_text()
    text = text.replace('fit = "data/', f'fit = "{studies}/data/')
    text = text.replace('validation = "data/', f'validation = "{studies}/data/')
    text = text.replace(
        'candidates = ["none", "delay", "pilot_lag", "pilot_lag2", "valve_lag", "delay+valve_lag"]',
        'candidates = ["delay"]',
    )
    text = text.replace("starts = 6", "starts = 1")
    (tmp_path / "id.toml").write_text(text)
    out = tmp_path / "out"
    assert (
        main(["identify", str(tmp_path / "id.toml"), "--out", str(out), "--next-tests", "2"]) == 0
    )
    printed = capsys.readouterr().out
    lines = [line for line in printed.splitlines() if line.startswith("next test:")]
    assert len(lines) == 2
    assert "step 1.0 cm" in lines[0]
    assert "predicted 95% intervals after it: layshaft_ratio [" in lines[0]
    import json

    record = json.loads((out / "record.json").read_text())
    assert record["next_tests"][0]["kind"] == "step"
