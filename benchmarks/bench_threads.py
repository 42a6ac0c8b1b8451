"""Benchmark of the BLAS thread limits (:mod:`swashlab.design.analysis.threads`, issue 16).

Run from the repository root::

    python benchmarks/bench_threads.py [--repeat 3] [--samples 100000] [--trials 384]
                                       [--starts 4] [--load] [--only evaluate,step,study,sweep]

Every workload runs in a fresh process, once with the default environment (no thread variable:
OpenBLAS starts with one thread per core, as a user's shell has it) and once with
``OPENBLAS_NUM_THREADS=1``, one right after the other, ``--repeat`` times alternating which goes
first; the median of each is printed with the ratio default/single (the issue asks for ≤ 1.05).
``--before`` adds the default environment with swashlab's limit switched off (the code before
issue 16) and the ratio before/default.

* ``evaluate``: :func:`~swashlab.design.analysis.evaluation.evaluate` of the 3-mass PI design
  (median of ``--calls`` calls in the process, after one warm-up call);
* ``step``: :func:`~swashlab.design.analysis.metrics.step_metrics` of its rotor output;
* ``study``: ``swashlab study run max-bandwidth.toml --quick`` in a temporary copy of
  ``studies/`` with the quick budget set to ``--trials``/``--starts`` (wall seconds);
* ``sweep``: ``swashlab sweep`` of ``--samples`` Sobol samples of the six rotor parameters around
  that design (inline ``[design]``, no study result needed) with ``--threads 1`` and ``2`` (wall
  seconds); the 2-thread/1-thread speed-up is printed for both environments.

``--load`` keeps one CPU-bound process busy meanwhile (a second user of the machine).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# "before": the default environment with swashlab's own limit switched off (the code before it)
OFF = """
import os
if os.environ.get("BENCH_THREADS_OFF"):
    from swashlab.design.analysis import threads
    threads._OneThread.__enter__ = lambda self: None
    threads._OneThread.__exit__ = lambda self, *exc: None
"""
SWASHLAB = [
    sys.executable,
    "-c",
    OFF + "import sys\nfrom swashlab.design.cli import main\nsys.exit(main())",
]
THREAD_VARIABLES = (
    "OPENBLAS_NUM_THREADS",
    "GOTO_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
)
ENVIRONMENTS = {
    "default": {},
    "single": {"OPENBLAS_NUM_THREADS": "1"},
    "before": {"BENCH_THREADS_OFF": "1"},
}

IN_PROCESS = (
    OFF
    + """
import statistics, sys, time
from swashlab.design.analysis import metrics
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis

design = Design(
    "3mass",
    thesis(),
    ControllerStructure(sca="PI", feedback_actuator="servo"),
    ControllerParameters.default(sca_kp=1.0, sca_ki=10.0, f2_f1=0.33),
)
rotor = design.state_space().channel("x_R", "x_i")
calls = {"evaluate": lambda: evaluate(design), "step": lambda: metrics.step_metrics(*rotor)}
call = calls[sys.argv[1]]
call()
seconds = []
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    call()
    seconds.append(time.perf_counter() - t)
print(statistics.median(seconds))
"""
)

SWEEP_FILE = """[sweep]
name = "bench-threads"
seed = 1
samples = {samples}
sampler = "sobol"
results = "results/bench-threads"

[design]
kind = "3mass"
values = {{ K_ls = 0.147, K_P = 1.0, K_I = 10.0, f2_f1 = 0.33 }}
structure = {{ sca = "PI", feedback_actuator = "servo" }}

[ranges]
blade_mass = {{ pct = 30 }}
blade_stiffness = {{ pct = 30 }}
blade_damping = {{ pct = 30 }}
swashplate_mass = {{ pct = 20 }}
swashplate_stiffness = {{ pct = 20 }}
swashplate_damping = {{ pct = 20 }}
"""


def _environment(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    return {**env, **extra}


def _in_process(name: str, calls: int) -> Callable[[dict[str, str]], float]:
    def run(env: dict[str, str]) -> float:
        out = subprocess.run(
            [sys.executable, "-c", IN_PROCESS, name, str(calls)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        return float(out.stdout.split()[-1])

    return run


def _wall(args: list[str], cwd: Path, clean: Path | None = None) -> Callable[[dict], float]:
    def run(env: dict[str, str]) -> float:
        if clean is not None:
            shutil.rmtree(clean, ignore_errors=True)
        t = time.perf_counter()
        subprocess.run(args, cwd=cwd, env=env, capture_output=True, check=True)
        return time.perf_counter() - t

    return run


def _study(folder: Path, trials: int, starts: int) -> Callable[[dict], float]:
    studies = folder / "studies"
    shutil.copytree(ROOT / "studies", studies)
    path = studies / "max-bandwidth.toml"
    text = path.read_text()
    text = re.sub(r"(?m)^quick_trials = \d+", f"quick_trials = {trials}", text)
    text = re.sub(r"(?m)^quick_starts = \d+", f"quick_starts = {starts}", text)
    path.write_text(text)
    args = [*SWASHLAB, "study", "run", str(path), "--quick", "--no-progress"]
    return _wall(args, folder, clean=studies / "results")


def _sweep(folder: Path, samples: int, threads: int) -> Callable[[dict], float]:
    path = folder / "bench-threads.toml"
    path.write_text(SWEEP_FILE.format(samples=samples))
    args = [*SWASHLAB, "sweep", str(path), "--no-progress", "--threads", str(threads)]
    return _wall(args, folder, clean=folder / "results")


def _measure(run: Callable[[dict], float], repeat: int, names: list[str]) -> dict[str, float]:
    """Median seconds per environment, measured one after the other, alternating the order."""
    times: dict[str, list[float]] = {name: [] for name in names}
    for k in range(repeat):
        for name in names if k % 2 == 0 else names[::-1]:
            times[name].append(run(_environment(ENVIRONMENTS[name])))
    return {name: statistics.median(t) for name, t in times.items()}


def _busy() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--calls", type=int, default=20, help="calls per process (evaluate, step)")
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--trials", type=int, default=384, help="the study's quick_trials")
    parser.add_argument("--starts", type=int, default=4, help="the study's quick_starts")
    parser.add_argument("--load", action="store_true", help="a CPU-bound process meanwhile")
    parser.add_argument("--only", default="evaluate,step,study,sweep")
    parser.add_argument(
        "--before",
        action="store_true",
        help="also the default environment with swashlab's limit switched off (the old code)",
    )
    args = parser.parse_args()
    chosen = args.only.split(",")
    names = ["default", "single"] + (["before"] if args.before else [])
    load = _busy() if args.load else None
    rows: list[tuple[str, dict[str, float]]] = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            work = {
                "evaluate": lambda: _in_process("evaluate", args.calls),
                "step": lambda: _in_process("step", args.calls),
                "study": lambda: _study(folder, args.trials, args.starts),
                "sweep --threads 1": lambda: _sweep(folder, args.samples, 1),
                "sweep --threads 2": lambda: _sweep(folder, args.samples, 2),
            }
            for label, build in work.items():
                if label.split()[0] not in chosen:
                    continue
                rows.append((label, _measure(build(), args.repeat, names)))
                t = rows[-1][1]
                line = f"{label:18s}" + "".join(f" {n} {t[n] * 1e3:9.1f} ms " for n in names)
                line += f" default/single {t['default'] / t['single']:5.2f}"
                if args.before:
                    line += f"  before/default {t['before'] / t['default']:5.2f}"
                print(line, flush=True)
    finally:
        if load is not None:
            load.kill()
            load.wait()
    sweeps = dict(rows)
    if "sweep --threads 1" in sweeps and "sweep --threads 2" in sweeps:
        for name in names:
            one, two = sweeps["sweep --threads 1"][name], sweeps["sweep --threads 2"][name]
            print(f"sweep speed-up 2 threads / 1 thread ({name} environment): {one / two:.2f}")
    print(
        f"(load: {'one CPU-bound process' if args.load else 'none added'}; "
        f"os.cpu_count() = {os.cpu_count()}; repeat = {args.repeat})"
    )


if __name__ == "__main__":
    main()
