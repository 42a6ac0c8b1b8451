"""Nonlinear 3-mass model, thesis LOW_F bench test (30 s): CasADi integrators vs scipy solve_ivp.

The baseline is what a user would script by hand: ``scipy.integrate.solve_ivp`` on the same
right-hand side (the CasADi function evaluated numerically, with its exact Jacobian for the
implicit methods), from the same initial state, to the same tolerances.

    python benchmarks/bench_simulation.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from swashlab.models import nonlinear_model, simulate, thesis
from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.simulation import InputSignal, equilibrium


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def low_f_case():
    """The LOW_F bench sine test on the 3-mass nonlinear model: parameters, model, grid, inputs."""
    test = BENCH_SINE_TESTS["LOW_F"]
    signals = {
        "x_i": InputSignal(0.0, test.pilot_amplitude_m, test.frequency_hz),
        "F_ext": InputSignal(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
    }
    return thesis(), nonlinear_model("3mass"), test, np.linspace(0.0, 30.0, 3001), signals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    params, system, test, grid, signals = low_f_case()

    def casadi_run(method: str):
        return simulate(system, params, grid, signals, initial_input={"F_ext": -5e3}, method=method)

    reference = casadi_run("cvodes")  # also builds and caches the integrator
    casadi_run("idas")
    results = {m: best_of(lambda m=m: casadi_run(m), args.repeat) for m in ("cvodes", "idas")}

    f, _ = system.functions()
    jac = f.factory("rhs_jacobian", ["x", "u", "p"], ["jac:xdot:x"])
    x0 = equilibrium(system, params, [0.0, -5e3, 0.0])
    p = params.vector()
    w = 2 * np.pi * test.frequency_hz

    def u(t):
        s = np.sin(w * t)
        return [test.pilot_amplitude_m * s, test.static_load_n + test.dynamic_load_n * s, 0.0]

    def rhs(t, x):
        return np.array(f(x, u(t), p)).ravel()

    def jacobian(t, x):
        return np.array(jac(x, u(t), p))

    baseline = {}
    deviation = {}
    for method in ("LSODA", "BDF", "Radau"):
        kwargs = {} if method == "LSODA" else {"jac": jacobian}

        def run(method=method, kwargs=kwargs):
            return solve_ivp(
                rhs, (0.0, 30.0), x0, method=method, t_eval=grid, rtol=1e-6, atol=1e-8, **kwargs
            )

        sol = run()
        baseline[method] = best_of(run, max(1, args.repeat // 2))
        deviation[method] = np.abs(sol.y[0] - reference.states[0]).max() * 1e-2

    print("Nonlinear 3-mass, LOW_F 30 s (best of runs, integrator already built)")
    for method, seconds in results.items():
        print(f"  casadi {method:7s} {seconds * 1e3:8.1f} ms")
    for method, seconds in baseline.items():
        ratio = seconds / results["cvodes"]
        print(
            f"  scipy  {method:7s} {seconds * 1e3:8.1f} ms   {ratio:6.1f}x slower than cvodes"
            f"   (max |x_p| difference {deviation[method]:.1e} m)"
        )


if __name__ == "__main__":
    main()
