"""models.runs: zero-copy evaluation, runs against an independent integration, failed runs."""

import casadi as ca
import numpy as np

from swashlab.models import nonlinear_model, simulate, thesis
from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.runs import (
    Waveform,
    equilibrium,
    evaluate_into,
    output_map,
    run,
    start_state,
)
from swashlab.models.simulation import InputSignal
from swashlab.models.system import Signal, SymbolicSystem


def test_evaluate_into_fills_column_major_results_like_numpy():
    # an (n, N) CasADi matrix is an (N, n) C-ordered numpy array; one p for every column
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    h = ca.Function("h", [x, u, p], [ca.vertcat(x[0] * p[0] + u, ca.sin(x[1]) - p[1] * u, x[1])])
    rng = np.random.default_rng(1)
    states, inputs, params = rng.normal(size=(7, 2)), rng.normal(size=(7, 1)), np.array([2.0, 3.0])
    result = np.empty((7, 3))
    evaluate_into(h.map("h7", "serial", 7, [2], []), {0: states, 1: inputs, 2: params}, result)
    expected = np.column_stack(
        [
            states[:, 0] * 2.0 + inputs[:, 0],
            np.sin(states[:, 1]) - 3.0 * inputs[:, 0],
            states[:, 1],
        ]
    )
    np.testing.assert_allclose(result, expected, rtol=1e-15, atol=0)


def test_run_equals_simulate_at_tighter_tolerances():
    # LOW_F on the 3-mass FCA for 3 s: models.runs (abstol 1e-6 on the scaled states, the
    # duration a parameter) against models.simulation (abstol 1e-8, its own integrator)
    params, system = thesis(), nonlinear_model("3mass")
    test = BENCH_SINE_TESTS["LOW_F"]
    grid = np.linspace(0.0, 3.0, 301)
    reference = simulate(
        system,
        params,
        grid,
        {
            "x_i": InputSignal(0.0, test.pilot_amplitude_m, test.frequency_hz),
            "F_ext": InputSignal(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
        },
        initial_input={"F_ext": test.static_load_n},
    )
    p = np.asarray(params.vector())
    result = run(
        system,
        p,
        3.0,
        {
            "x_i": Waveform(0.0, test.pilot_amplitude_m, test.frequency_hz),
            "F_ext": Waveform(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
        },
        guess=start_state(system, p, params.supply_pressure, params.tank_pressure),
        samples=300,
    )
    assert result.ok, result.reason
    np.testing.assert_allclose(result.time, grid, rtol=0, atol=1e-12)
    assert np.ptp(result["x_p"]) > 1e-3  # it moved
    np.testing.assert_allclose(result["x_p"], reference["x_p"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(result["P_A"], reference["P_A"], rtol=0, atol=2e3)
    for name in system.output_names:
        assert result[name].flags["C_CONTIGUOUS"]
    # the output map applied to simulate's states gives simulate's outputs
    u = np.array([reference["x_p"] * 0 + 0.0] * len(system.inputs))
    u[system.index("inputs", "x_i")] = test.pilot_amplitude_m * np.sin(
        2 * np.pi * test.frequency_hz * grid
    )
    u[system.index("inputs", "F_ext")] = test.static_load_n + test.dynamic_load_n * np.sin(
        2 * np.pi * test.frequency_hz * grid
    )
    y = np.empty((grid.size, len(system.outputs)))
    evaluate_into(output_map(system, grid.size), {0: reference.states.T, 1: u.T, 2: p}, y)
    np.testing.assert_allclose(y[:, system.index("outputs", "x_p")], reference["x_p"], rtol=1e-14)


def _failing_system() -> SymbolicSystem:
    """dx/dt = u − √x (a tank drained through an orifice): from the equilibrium x = 1 at u = 1,
    a step of u to −1 empties it within 1 s, where √x stops being real and the right-hand side
    is NaN."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    return SymbolicSystem(
        name="failing",
        states=(Signal("x", "m", "state"),),
        inputs=(Signal("u", "m/s", "input"),),
        outputs=(Signal("y", "m", "the state"),),
        x=x,
        u=u,
        p=ca.SX.sym("p", 0),
        rhs=u - ca.sqrt(x),
        y=x,
        parameter_names=(),
    )


def test_a_run_that_fails_is_a_result_with_its_reason():
    system = _failing_system()
    waves = {"u": Waveform(offset=1.0, step=-2.0, step_time=0.2, step_rate=200.0)}
    result = run(system, [], 3.0, waves, guess=np.array([0.5]), samples=30)
    assert not result.ok
    assert "integrator failed" in result.reason
    calm = run(system, [], 0.5, {"u": Waveform(offset=1.0)}, guess=np.array([0.5]), samples=10)
    assert calm.ok, calm.reason
    np.testing.assert_allclose(calm["y"], np.ones(11), rtol=0, atol=1e-9)


def test_an_equilibrium_asked_again_is_the_same_numbers_and_a_copy():
    # the sine tests of one rig all start from rest: the second answer is the first's, and the
    # caller may write into what it gets
    params, system = thesis(), nonlinear_model("3mass")
    p = np.asarray(params.vector())
    guess = start_state(system, p, params.supply_pressure, params.tank_pressure)
    u = np.array([0.0, -5e3, 0.0])
    first, reason = equilibrium(system, p, u, guess)
    assert reason == ""
    f, _ = system.functions()
    assert np.abs(np.array(f(first, u, p))).max() <= 1e-6  # a steady state
    kept = first.copy()
    first[:] = np.nan
    again, _ = equilibrium(system, p, u, guess)
    assert np.array_equal(again, kept)
    # another load is another equilibrium: the piston gives way under 2 kN more
    other, _ = equilibrium(system, p, np.array([0.0, -7e3, 0.0]), guess)
    assert not np.array_equal(other, kept)
