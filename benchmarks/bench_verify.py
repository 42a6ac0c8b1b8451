"""Nonlinear verification speed: one 30 s bench run three ways, the eleven bench tests, a design.

One 30 s single-FCA bench run (the nonlinear 3-mass FCA, LOW_F: ±1 cm at 0.217 Hz against
5 kN ± 1 kN, 3001 samples) by

- today's ``models.simulation.simulate`` (CasADi cvodes, BDF order ≤ 2, abstol 1e-8);
- ``models.runs.run``, the path the rig uses (cvodes, BDF order ≤ 2, abstol 1e-6 and reltol
  1e-4 on the scaled states, the duration a parameter of one compiled integrator);
- scipy ``solve_ivp(method="LSODA")`` on the same right-hand side from the same initial state,
  at the tolerances of ``models.runs``;

then all eleven bench tests on the three-FCA rig and the full verification of the main study's
best design (``tests/verify/best_design.json``), each as a multiple of one ``models.runs`` run.
Ratios are what to compare across machines (absolute speeds differ ~3×). Each line gives the
wall time and the process's CPU time (``time.process_time``): on a machine shared with other
jobs the CPU time, which the others' load barely moves, is the one to take ratios of.

    python benchmarks/bench_verify.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from bench_simulation import best_of, low_f_case
from scipy.integrate import solve_ivp

from swashlab.design.study.run import design_from_dict
from swashlab.design.verify import verify_design
from swashlab.design.verify.bench import replay
from swashlab.models import simulate
from swashlab.models.replay import Rig
from swashlab.models.runs import TOLERANCES, Waveform, run, start_state

BEST = Path(__file__).resolve().parents[1] / "tests" / "verify" / "best_design.json"


def cpu_of(fn, repeat: int = 1) -> float:
    """Smallest process CPU time [s] of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    params, system, test, grid, signals = low_f_case()
    waves = {
        "x_i": Waveform(0.0, test.pilot_amplitude_m, test.frequency_hz),
        "F_ext": Waveform(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
    }
    p = np.asarray(params.vector())
    guess = start_state(system, p, params.supply_pressure, params.tank_pressure)

    def today():
        return simulate(system, params, grid, signals, initial_input={"F_ext": -5e3})

    def new():
        return run(system, p, 30.0, waves, guess=guess, samples=3000)

    reference, fast = today(), new()  # build and cache both integrators
    # interleaved, so that a change in the machine's load hits both alike
    pairs = [(best_of(today, 1), best_of(new, 1)) for _ in range(args.repeat)]
    t_today = min(a for a, _ in pairs)
    t_new = min(b for _, b in pairs)
    cpu_pairs = [(cpu_of(today), cpu_of(new)) for _ in range(args.repeat)]
    c_today = min(a for a, _ in cpu_pairs)
    c_new = min(b for _, b in cpu_pairs)
    deviation = np.abs(fast["x_p"] - reference["x_p"]).max()

    f, _ = system.functions()
    x0 = reference.states[:, 0]
    w = 2 * np.pi * test.frequency_hz

    def rhs(t, x):
        s = np.sin(w * t)
        u = [test.pilot_amplitude_m * s, test.static_load_n + test.dynamic_load_n * s, 0.0]
        return np.array(f(x, u, p)).ravel()

    def lsoda():
        return solve_ivp(
            rhs,
            (0.0, 30.0),
            x0,
            method="LSODA",
            t_eval=grid,
            rtol=TOLERANCES["reltol"],
            atol=TOLERANCES["abstol"],
        )

    sol = lsoda()
    t_lsoda = best_of(lsoda, max(1, args.repeat // 2))
    lsoda_dev = np.abs(sol.y[0] * 1e-2 - reference["x_p"]).max()

    rig = Rig(params)
    replay(rig, ["FWD_CYC"])  # build the rig's integrator
    t_bench = best_of(lambda: replay(rig, []), 1)
    c_bench = cpu_of(lambda: replay(rig, []))
    design = design_from_dict(json.loads(BEST.read_text())["design"])
    verify_design(design, quick=True)  # build the design's rigs
    t_verify = best_of(lambda: verify_design(design), 1)
    c_verify = cpu_of(lambda: verify_design(design))
    c_new_after = cpu_of(new, args.repeat)  # the unit again, after the long measurements

    print("One 30 s single-FCA bench run (nonlinear 3-mass, LOW_F; best of runs, built)")
    print(f"  models.simulation.simulate (today)  {t_today * 1e3:8.1f} ms")
    print(
        f"  models.runs.run                      {t_new * 1e3:8.1f} ms   "
        f"{t_today / t_new:5.2f}x faster than today   (max |x_p| difference {deviation:.1e} m)"
    )
    print(
        f"  scipy solve_ivp LSODA                {t_lsoda * 1e3:8.1f} ms   "
        f"{t_lsoda / t_new:5.1f}x slower than models.runs (max |x_p| difference {lsoda_dev:.1e} m)"
    )
    for label, seconds in (
        ("All eleven bench tests on the rig", t_bench),
        ("Full verification of the best design", t_verify),
    ):
        print(f"  {label:37s} {seconds:7.2f} s    {seconds / t_new:5.0f}x one models.runs run")
    unit = min(c_new, c_new_after)
    print("CPU time (process_time; best of runs)")
    print(
        f"  simulate {c_today * 1e3:.1f} ms, models.runs.run {c_new * 1e3:.1f} ms "
        f"(again after the rig runs: {c_new_after * 1e3:.1f} ms): {c_today / c_new:.2f}x faster"
    )
    for label, seconds in (
        ("All eleven bench tests on the rig", c_bench),
        ("Full verification of the best design", c_verify),
    ):
        print(f"  {label:37s} {seconds:7.2f} s    {seconds / unit:5.0f}x one models.runs run")


if __name__ == "__main__":
    main()
