"""Nonlinear verification speed: one 30 s bench run against a baseline tree, LSODA, the eleven
bench tests and the full verification of one design, all in one run.

One 30 s single-FCA bench run is the nonlinear 3-mass FCA in the thesis's LOW_F sine test (±1 cm
at 0.217 Hz against 5 kN ± 1 kN, 3001 samples, from the equilibrium under the static load):

- ``--baseline PATH``: a checkout of an older swashlab (``git worktree add /tmp/base 182cab4``,
  the main of when issue 11 was filed) runs ``models.simulation.simulate`` of that case in a
  worker process that imports ``swashlab.models`` from PATH (a temporary folder maps
  ``swashlab/models`` and ``swashlab/design`` to PATH's); every measurement of the worker is
  interleaved with one of this tree, so that a change in the machine's load hits both alike;
- this tree's ``models.runs.run`` (the path of the rig, the bench replays and ``verify``) and
  its ``models.simulation.simulate`` (abstol 1e-8, the old tolerances);
- scipy ``solve_ivp(method="LSODA")`` on the same right-hand side from the same initial state,
  at the tolerances of ``models.runs``;

then all eleven bench tests on the three-FCA rig and the full verification of the main study's
best design (``tests/verify/best_design.json``), each as a multiple of one ``models.runs`` run.
Figures are best-of-``--repeat`` CPU time (``time.process_time``, of the measuring process),
which other jobs on a shared machine move far less than wall time; wall times are printed too,
with the load average. Ratios are what to compare across machines (absolute speeds differ ~3x).

    python benchmarks/bench_verify.py [--repeat 7] [--baseline /tmp/base-h11]
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # as the CLI does: one BLAS thread, CPU time = work

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from bench_simulation import low_f_case  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from swashlab.design.study.run import design_from_dict  # noqa: E402
from swashlab.design.verify import verify_design  # noqa: E402
from swashlab.design.verify.bench import replay  # noqa: E402
from swashlab.models import simulate  # noqa: E402
from swashlab.models.replay import Rig  # noqa: E402
from swashlab.models.runs import TOLERANCES, Waveform, run, start_state  # noqa: E402

BEST = Path(__file__).resolve().parents[1] / "tests" / "verify" / "best_design.json"

WORKER = r"""
import sys, time
import numpy as np
import swashlab.models as models
from swashlab.models import nonlinear_model, simulate, thesis
from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.simulation import InputSignal

test = BENCH_SINE_TESTS["LOW_F"]
signals = {
    "x_i": InputSignal(0.0, test.pilot_amplitude_m, test.frequency_hz),
    "F_ext": InputSignal(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
}
params, system, grid = thesis(), nonlinear_model("3mass"), np.linspace(0.0, 30.0, 3001)

def once():
    return simulate(system, params, grid, signals, initial_input={"F_ext": -5e3})

x_p = once()["x_p"]
print(models.__file__, flush=True)
for line in sys.stdin:
    if line.strip() == "x_p":
        print(" ".join(repr(float(v)) for v in x_p), flush=True)
        continue
    cpu, wall = time.process_time(), time.perf_counter()
    once()
    print(time.process_time() - cpu, time.perf_counter() - wall, flush=True)
"""


class Baseline:
    """A worker process running the LOW_F bench run of the swashlab tree at ``path``."""

    def __init__(self, path: Path) -> None:
        for sub in ("models", "design"):
            if not (path / sub / "__init__.py").exists():
                raise SystemExit(f"--baseline {path}: no {sub}/ package (a swashlab checkout?)")
        self._folder = tempfile.TemporaryDirectory(prefix="swashlab-baseline-")
        package = Path(self._folder.name) / "swashlab"
        package.mkdir()
        for sub in ("models", "design"):
            (package / sub).symlink_to(path / sub)
        env = {**os.environ, "PYTHONPATH": self._folder.name}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=self._folder.name,
        )
        self.module = self.proc.stdout.readline().strip()
        if not self.module.startswith(self._folder.name):
            self.close()
            raise SystemExit(f"--baseline {path}: the worker imported {self.module!r}")

    def once(self) -> tuple[float, float]:
        """(CPU, wall) seconds of one bench run in the worker."""
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()
        cpu, wall = self.proc.stdout.readline().split()
        return float(cpu), float(wall)

    def x_p(self) -> np.ndarray:
        self.proc.stdin.write("x_p\n")
        self.proc.stdin.flush()
        return np.array([float(v) for v in self.proc.stdout.readline().split()])

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)
        self._folder.cleanup()


def timed(fn) -> tuple[float, float]:
    """(CPU, wall) seconds of one call of ``fn``."""
    cpu, wall = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - cpu, time.perf_counter() - wall


def best(pairs: list[tuple[float, float]]) -> tuple[float, float]:
    return min(p[0] for p in pairs), min(p[1] for p in pairs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline", type=Path, help="a swashlab checkout to compare against")
    parser.add_argument("--lsoda-repeat", type=int, default=1)
    args = parser.parse_args()

    params, system, test, grid, signals = low_f_case()
    waves = {
        "x_i": Waveform(0.0, test.pilot_amplitude_m, test.frequency_hz),
        "F_ext": Waveform(test.static_load_n, test.dynamic_load_n, test.frequency_hz),
    }
    p = np.asarray(params.vector())
    guess = start_state(system, p, params.supply_pressure, params.tank_pressure)

    def today_simulate():
        return simulate(system, params, grid, signals, initial_input={"F_ext": -5e3})

    def new():
        return run(system, p, 30.0, waves, guess=guess, samples=3000)

    reference, fast = today_simulate(), new()  # build and cache both integrators
    base = Baseline(args.baseline.resolve()) if args.baseline else None
    times: dict[str, list[tuple[float, float]]] = {"base": [], "simulate": [], "run": []}
    for _ in range(args.repeat):  # interleaved
        if base:
            times["base"].append(base.once())
        times["run"].append(timed(new))
        times["simulate"].append(timed(today_simulate))
    base_dev = np.abs(base.x_p() - fast["x_p"]).max() if base else float("nan")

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
    lsoda_dev = np.abs(sol.y[0] * 1e-2 - fast["x_p"]).max()
    t_lsoda = best([timed(lsoda) for _ in range(args.lsoda_repeat)])

    rig = Rig(params)
    replay(rig, ["FWD_CYC"])  # build the rig's integrator
    design = design_from_dict(json.loads(BEST.read_text())["design"])
    verify_design(design, quick=True)  # build the design's rigs
    bench, verify = [], []
    for _ in range(3):  # interleaved with the unit again
        bench.append(timed(lambda: replay(rig, [])))
        verify.append(timed(lambda: verify_design(design)))
        times["run"].append(timed(new))
    if base:
        base.close()

    unit = best(times["run"])
    load = os.getloadavg()
    print(
        "One 30 s single-FCA bench run (nonlinear 3-mass, LOW_F, 3001 samples); best of "
        f"{args.repeat}, interleaved; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    print(f"  {'':44s} {'CPU':>9s} {'wall':>9s}")

    def line(label: str, figures: tuple[float, float], note: str = "") -> None:
        print(f"  {label:44s} {figures[0] * 1e3:7.1f}ms {figures[1] * 1e3:7.1f}ms  {note}")

    if base:
        b = best(times["base"])
        line(f"baseline {args.baseline} simulate", b, f"(worker: {Path(base.module).parent})")
    line("this tree: models.simulation.simulate", best(times["simulate"]))
    line("this tree: models.runs.run", unit)
    if base:
        print(
            f"  -> models.runs.run is {b[0] / unit[0]:.2f}x faster than the baseline in CPU "
            f"({b[1] / unit[1]:.2f}x wall); max |x_p| difference {base_dev:.1e} m"
        )
    line("scipy solve_ivp LSODA (same rhs, tolerances)", t_lsoda)
    print(
        f"  -> LSODA is {t_lsoda[0] / unit[0]:.0f}x slower than models.runs.run in CPU "
        f"({t_lsoda[1] / unit[1]:.0f}x wall); max |x_p| difference {lsoda_dev:.1e} m"
    )
    for label, pairs in (
        ("all eleven bench tests on the rig", bench),
        ("full verification of the best design", verify),
    ):
        c, wl = best(pairs)
        print(
            f"  {label:44s} {c:8.2f}s {wl:8.2f}s  {c / unit[0]:5.1f}x one models.runs run in "
            f"CPU ({wl / unit[1]:.1f}x wall)"
        )


if __name__ == "__main__":
    main()
