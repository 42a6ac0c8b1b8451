"""The nonlinear 3-mass model: its linearisation, small and large steps, the LOW_F bench test."""

import numpy as np
import pytest

from swashlab.models import InputSignal, build, linear_model, nonlinear_model, simulate, thesis
from swashlab.models.plants import KINDS
from swashlab.models.simulation import equilibrium, null_state

P = thesis()
STEP_TIME = np.linspace(0.0, 0.5, 2001)


@pytest.mark.parametrize("kind", KINDS)
def test_jacobian_at_null_equals_the_linear_model(kind):
    # One source of truth: the Merritt-form linear model must be the exact linearisation of
    # the nonlinear one. Coulomb friction has no derivative at v = 0, so it is off here.
    # The smoothings of sqrt(dP) (100 Pa) change the slopes by ~(100/1e7)² = 1e-10.
    p = P.replace(piston_coulomb_friction=0.0)
    nonlinear = nonlinear_model(kind)
    jac = nonlinear.linearize(null_state(nonlinear, p)).numeric(p)
    lin = linear_model(kind).numeric(p)
    f_hz = np.logspace(-2, 3.5, 200)
    g_jac, g_lin = jac.frequency_response(f_hz), lin.frequency_response(f_hz)
    for o, out in enumerate(s.name for s in lin.outputs):
        o_jac = [s.name for s in jac.outputs].index(out)
        for i in range(len(lin.inputs)):
            ref = np.abs(g_lin[o, i]).max()
            if ref == 0:
                assert np.abs(g_jac[o_jac, i]).max() == 0
                continue
            err = np.abs(g_jac[o_jac, i] - g_lin[o, i]).max() / ref
            assert err < 1e-8, (out, lin.inputs[i].name, err)


def test_null_is_an_equilibrium_with_mean_pressures():
    system = nonlinear_model("3mass")
    x = equilibrium(system, P)
    np.testing.assert_allclose(x, null_state(system, P), atol=1e-12)
    f, _ = system.functions()
    assert np.abs(np.array(f(x, [0, 0, 0], P.vector()))).max() < 1e-12


def _steps(step_m, params):
    nonlinear = simulate(nonlinear_model("3mass"), params, STEP_TIME, {"x_i": InputSignal(step_m)})
    linear = simulate(build("3mass"), params, STEP_TIME, {"x_i": InputSignal(step_m)})
    return nonlinear, linear


def test_small_step_matches_the_linear_model():
    # 0.1 mm pilot step (0.15 mm of cylinder travel): the valve and chamber nonlinearities are
    # second order in the amplitude, so the 2 % of the step is a loose bound.
    step = 1e-4
    nonlinear, linear = _steps(step, P)
    final = 1.5 * step
    deviation = np.abs(nonlinear["x_p"] - linear["x_p"]).max() / final
    assert deviation < 0.02, deviation
    assert nonlinear["x_p"][-1] == pytest.approx(-final, rel=1e-3)


def test_coulomb_friction_compresses_the_oil_column():
    # With seal friction F_c the piston stops short by about F_c / k_h, the oil column's
    # stiffness k_h = 4·beta·A²/V_t (1.9e7 N/m): 100 N -> 5 µm on a 150 µm step. The model
    # must show that order (0.5..2 x, since the rotor load shares the friction transient).
    friction = 100.0
    nonlinear, linear = _steps(1e-4, P.replace(piston_coulomb_friction=friction))
    k_h = 4 * P.bulk_modulus * P.piston_area**2 / (2 * P.chamber_volume)
    deviation = np.abs(nonlinear["x_p"] - linear["x_p"]).max()
    assert 0.5 * friction / k_h < deviation < 2.0 * friction / k_h, deviation


def test_large_step_velocity_stays_within_valve_capacity(capsys):
    # 1 cm pilot step: the spool opens 0.88 mm. Piston velocity can never exceed what the
    # fully open valve passes with the whole supply-to-tank drop across it (sqrt(2)·K_q·x_max,
    # the end of the flow-pressure parabola), divided by A_P.
    step = 1e-2
    nonlinear, linear = _steps(step, P)
    v_peak = np.abs(nonlinear["v_p"]).max()
    v_capacity = P.valve_flow_capacity / P.piston_area
    assert v_peak < v_capacity, (v_peak, v_capacity)
    assert np.abs(nonlinear["x_v"]).max() <= P.valve_max_opening
    departure = np.abs(nonlinear["x_p"] - linear["x_p"]).max() / (1.5 * step)
    with capsys.disabled():
        print(
            f"\n1 cm step: peak v_p {v_peak:.3f} m/s (linear {np.abs(linear['v_p']).max():.3f},"
            f" capacity {v_capacity:.3f}); largest departure from linear {departure:.1%}"
        )
    # the pressure-dependent flow gain sqrt(P_S - P_A) makes the large step measurably
    # nonlinear, but it still settles on the lever's -b/a·x_i
    assert 0.001 < departure < 0.2
    assert nonlinear["x_p"][-1] == pytest.approx(-1.5 * step, rel=1e-3)


def test_low_f_bench_sine_keeps_pressures_physical():
    # thesis 3.1.4.2.1: 0.217 Hz, ±1 cm at the pilot input, 5 kN static ± 1 kN dynamic load
    # (opposing extension). The dynamic load's frequency is not given; the pilot's is used.
    time = np.linspace(0.0, 30.0, 3001)
    sim = simulate(
        nonlinear_model("3mass"),
        P,
        time,
        {"x_i": InputSignal(0.0, 0.01, 0.217), "F_ext": InputSignal(-5e3, -1e3, 0.217)},
        initial_input={"F_ext": -5e3},
    )
    for chamber in ("P_A", "P_B"):
        assert sim[chamber].min() > P.tank_pressure, chamber
        assert sim[chamber].max() < P.supply_pressure, chamber
    # the static load is carried by the load pressure: A_P·P_L = 5 kN on average
    assert np.mean(sim["P_L"]) * P.piston_area == pytest.approx(5e3, rel=0.02)
    # amplitude 1.5 cm: the bench shows -0.05 dB at LOW_F, the linear model -0.003 dB
    settled = time > 10.0
    amplitude = 0.5 * (sim["x_p"][settled].max() - sim["x_p"][settled].min())
    assert amplitude == pytest.approx(0.015, rel=0.01)
