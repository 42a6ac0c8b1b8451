"""µs per evaluation of the optimisers' batched evaluator, this tree against a baseline, one run.

    python benchmarks/bench_batch_evaluator.py --baseline /tmp/head9pp [--repeat 3]

``--baseline`` is a ``PYTHONPATH`` entry that maps ``swashlab`` to another checkout (e.g.
``/tmp/head9pp``). Two workloads, each what an optimiser's batch costs in that tree:

- ``robust``: the Optuna objective of ``studies/robust-bandwidth.toml`` (``RobustEvaluator``:
  64 designs × 81 plant samples in one batch) — µs per design × sample;
- ``nominal``: the evaluator of ``studies/max-bandwidth-extended.toml``'s problem
  (``study_problem(ctx).evaluator``, what the Sobol screen and Optuna call) on 4096 designs —
  µs per design.

Each measurement runs in its own process (``OPENBLAS_NUM_THREADS=1``), baseline and this tree
alternating ``--repeat`` times; the best CPU time (user + system) of each is kept, and the
ratio baseline / this tree printed beside the load average. The two trees' arrays are compared
key by key (the largest relative difference; 0 means bit for bit).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"


def _robust(repeat: int) -> tuple[float, float, int, dict]:
    from swashlab.design.analysis.batch import BatchEvaluator
    from swashlab.design.optimise.robust import RobustEvaluator, sample_set
    from swashlab.design.study.run import StudyContext, optuna_specs
    from swashlab.design.study.schema import load_study

    study = load_study(STUDIES / "robust-bandwidth.toml")
    ctx = StudyContext(study)
    box = study.robust.box(ctx.params)
    names, samples = sample_set(
        ctx.params, box, vertices=True, samples=study.robust.samples, seed=study.study.seed
    )
    _, objectives, constraints = optuna_specs(ctx)
    batch = BatchEvaluator(
        ctx.kind, ctx.structure, ctx.params, ctx.controller, (*ctx.variables, *names)
    )
    robust = RobustEvaluator(
        batch, len(ctx.variables), samples, objectives, constraints, study.robust.usage_at
    )
    designs = _designs(study, 64)
    robust.evaluate(designs[:2])  # warm-up (compilation, caches)
    wall, cpu, out = _best(lambda: robust.evaluate(designs), repeat)
    return wall, cpu, designs.shape[0] * samples.shape[0], out


def _nominal(repeat: int) -> tuple[float, float, int, dict]:
    from swashlab.design.study.run import StudyContext, study_problem
    from swashlab.design.study.schema import load_study

    study = load_study(STUDIES / "max-bandwidth-extended.toml")
    evaluator = study_problem(StudyContext(study)).evaluator
    designs = _designs(study, 4096)
    evaluator.evaluate(designs[:2])
    wall, cpu, out = _best(lambda: evaluator.evaluate(designs), repeat)
    return wall, cpu, designs.shape[0], out


def _designs(study, n: int) -> np.ndarray:
    rng = np.random.default_rng(13)
    low = np.array([v.low for v in study.variables], float)
    high = np.array([v.high for v in study.variables], float)
    return low + rng.random((n, low.size)) * (high - low)


def _best(fn, repeat: int) -> tuple[float, float, dict]:
    wall = cpu = float("inf")
    out = {}
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return wall, cpu, out


def worker(job: str, save: Path, repeat: int) -> None:
    """Time one workload in this process and save its figures and arrays."""
    wall, cpu, n, out = {"robust": _robust, "nominal": _nominal}[job](repeat)
    np.savez(save, **{k: np.asarray(v) for k, v in out.items()})
    import swashlab.design

    tree = str(Path(swashlab.design.__file__).resolve().parents[1])
    print(json.dumps({"wall_us": wall / n * 1e6, "cpu_us": cpu / n * 1e6, "n": n, "tree": tree}))


def _run(job: str, pythonpath: str | None, save: Path, repeat: int) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--worker", job, "--save", str(save), "--repeat", str(repeat)]
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, cwd="/")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _difference(a: Path, b: Path) -> str:
    x, y = np.load(a), np.load(b)
    worst, name = 0.0, ""
    for key in sorted(set(x.files) & set(y.files)):
        u, v = x[key].astype(float), y[key].astype(float)
        both = np.isfinite(u) & np.isfinite(v)
        if not np.array_equal(np.isnan(u), np.isnan(v)):
            return f"{key}: nan in one tree only"
        d = np.abs(u[both] - v[both]) / np.maximum(np.abs(u[both]), 1e-300)
        if d.size and d.max() > worst:
            worst, name = float(d.max()), key
    return f"{len(set(x.files) & set(y.files))} common keys, largest relative difference " + (
        f"{worst:.2e} ({name})" if worst else "0 (bit for bit)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="PYTHONPATH entry mapping swashlab to the baseline")
    parser.add_argument("--jobs", nargs="+", default=["robust", "nominal"])
    parser.add_argument("--repeat", type=int, default=3, help="processes per tree and job")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--save", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.save, args.repeat)
        return
    trees = ([("baseline", args.baseline)] if args.baseline else []) + [("this tree", None)]
    units = {"robust": "µs per design × sample", "nominal": "µs per design"}
    with tempfile.TemporaryDirectory() as tmp:
        for job in args.jobs:
            figures: dict[str, list[dict]] = {label: [] for label, _ in trees}
            loads = []
            for k in range(args.repeat):
                for label, path in trees:
                    save = Path(tmp) / f"{job}-{label.replace(' ', '_')}.npz"
                    figures[label].append(_run(job, path, save, 1 if k else 2))
                    loads.append(os.getloadavg()[0])
            print(f"{job}: {units[job]}, best of {args.repeat} processes each")
            best = {}
            for label, runs in figures.items():
                best[label] = min(r["cpu_us"] for r in runs)
                wall = min(r["wall_us"] for r in runs)
                print(
                    f"  {label:10s} CPU {best[label]:8.1f}   wall {wall:8.1f}   ({runs[0]['tree']})"
                )
            if args.baseline:
                ratio = best["baseline"] / best["this tree"]
                print(
                    f"  ratio baseline / this tree (CPU): {ratio:.2f}x; load average"
                    f" {min(loads):.1f}-{max(loads):.1f}"
                )
                print(
                    "  "
                    + _difference(
                        Path(tmp) / f"{job}-baseline.npz", Path(tmp) / f"{job}-this_tree.npz"
                    )
                )


if __name__ == "__main__":
    main()
