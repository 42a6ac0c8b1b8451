"""The bench response of a structure against independent references: the closed-loop linear
models' own state spaces, python-control's feedback interconnection for the in-loop valve lag,
closed forms for the outside-the-loop additions; and the D-optimal next test against a brute
force search on finite-difference Jacobians."""

import control
import numpy as np
import pytest

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.design_of_experiments import next_tests
from swashlab.design.identify.fit import BodeProblem, pack
from swashlab.design.identify.response import FreeParameter, Structure, plant_free
from swashlab.models import linear_model, thesis

BASE = thesis()
F_HZ = np.array([0.3, 2.0, 7.0, 25.0])


def _additions_structure(names, values):
    free = tuple(p for n in names for p in ADDITIONS[n].parameters)
    theta = [p.to_theta(values[p.name]) for p in free]
    return Structure("1mass", BASE, free, tuple(names)), theta


@pytest.mark.parametrize("kind", ["1mass", "2mass", "3mass"])
def test_without_additions_it_is_the_closed_loop_linear_model(kind):
    bode = Structure(kind, BASE, (), ()).bode(np.zeros(0), F_HZ)
    g = linear_model(kind).numeric(BASE).frequency_response(F_HZ)[0, 0] / -1.5
    np.testing.assert_allclose(bode[0], 20 * np.log10(np.abs(g)), atol=1e-9)
    np.testing.assert_allclose(bode[1], -np.degrees(np.angle(g)), atol=1e-8)


def test_the_valve_lag_sits_inside_the_loop():
    structure, theta = _additions_structure(["valve_lag"], {"valve_lag_s": 0.01})
    bode = structure.bode(theta, F_HZ)
    plant = linear_model("1mass", "open").to_control(BASE)[0, 0]  # x_v -> x_p
    lag = control.tf([1.0], [0.01, 1.0])
    k = BASE.layshaft_ratio / (BASE.lever_a + BASE.lever_b)
    loop = control.feedback(k * BASE.lever_b * lag * plant, BASE.lever_a / BASE.lever_b)
    g = -np.asarray(control.frequency_response(loop, 2 * np.pi * F_HZ).complex).ravel() / -1.5
    np.testing.assert_allclose(bode[0], 20 * np.log10(np.abs(g)), atol=1e-8)
    np.testing.assert_allclose(bode[1], -np.degrees(np.unwrap(np.angle(g))), atol=1e-7)


def test_outside_the_loop_additions_multiply_the_response():
    values = {
        "delay_s": 0.013,
        "pilot_frequency_hz": 12.0,
        "pilot_damping": 0.8,
        "measurement_gain": 0.98,
        "measurement_lag_s": 0.004,
    }
    names = ["delay", "pilot_lag2", "measurement_gain", "measurement_lag"]
    structure, theta = _additions_structure(names, values)
    bode = structure.bode(theta, F_HZ)
    dense = np.sort(np.r_[np.geomspace(1e-3, 25.0, 4000), F_HZ])  # unwrap continuously
    s = 2j * np.pi * dense
    wn = 2 * np.pi * 12.0
    factor = np.exp(-s * 0.013) * wn**2 / (s**2 + 2 * 0.8 * wn * s + wn**2) * 0.98
    factor = factor / (1 + 0.004 * s)
    g = linear_model("1mass").numeric(BASE).frequency_response(dense)[0, 0] / -1.5 * factor
    at = np.searchsorted(dense, F_HZ)
    np.testing.assert_allclose(bode[0], 20 * np.log10(np.abs(g[at])), atol=1e-9)
    np.testing.assert_allclose(bode[1], -np.degrees(np.unwrap(np.angle(g)))[at], atol=1e-8)


def test_the_first_next_test_is_the_brute_force_d_optimum():
    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, BASE),
        ADDITIONS["delay"].parameters[0],
    )
    structure = Structure("1mass", BASE, free, ("delay",))
    f_fit = np.array([0.217, 0.868, 6.944])
    fit = BodeProblem(structure, f_fit).fit(
        pack([-0.05, -0.19, -1.28], [1.96, 7.51, 63.64], 0.1, 1.0), starts=2
    )
    proposed = next_tests(fit, 1, (0.1, 7.0), 0.01, 0.1, 1.0, grid=40)[0]

    def rows(f_hz):  # central differences of the weighted Bode response in θ
        h = 1e-6
        cols = []
        for e in np.eye(2):
            up, down = (
                structure.bode(fit.theta + h * e, f_hz),
                structure.bode(fit.theta - h * e, f_hz),
            )
            cols.append(((up - down) / (2 * h) / np.array([[0.1], [1.0]])).T)
        return np.stack(cols, axis=-1)  # (n_f, 2, k)

    grid = np.geomspace(0.1, 7.0, 40)
    base_rows = rows(f_fit).reshape(-1, 2)
    s2 = fit.rss / (fit.n - fit.k)
    info = base_rows.T @ base_rows / s2
    gains = [np.linalg.slogdet(info + r.T @ r / s2)[1] for r in rows(grid)]
    assert proposed.frequency_hz == pytest.approx(grid[int(np.argmax(gains))], rel=1e-12)
    cov = np.linalg.inv(
        info + rows(grid)[int(np.argmax(gains))].T @ rows(grid)[int(np.argmax(gains))] / s2
    )
    half = 1.96 * np.sqrt(cov[1, 1]) * free[1].scale
    low, high = proposed.intervals["delay_s"]
    assert (high - low) / 2 == pytest.approx(half, rel=1e-4)


def test_free_parameter_scaling_round_trips():
    p = FreeParameter("x", "s", 0.0, 0.05, 0.01, False)
    assert p.from_theta(p.to_theta(0.0123)) == pytest.approx(0.0123, rel=1e-15)
    q = FreeParameter("y", "-", 0.1, 2.0, 0.5, True)
    assert q.from_theta(q.to_theta(0.77)) == pytest.approx(0.77, rel=1e-15)
