"""Benchmark of :func:`swashlab.design.robustness.sweep.run_sweep` on the shipped robust sweep.

Run from the repository root (after ``swashlab study run studies/max-bandwidth-extended.toml``,
whose best design the sweep uses)::

    python benchmarks/bench_sweep.py [--samples 1000000] [--threads 1] [--engine fast]

It runs ``studies/robust-sweep.toml`` (the 13-state 3-mass closed loop, six rotor parameters,
Sobol) with ``--samples`` samples into a temporary folder and prints the wall and CPU seconds,
µs/sample, the split between matrix generation and the metrics (eigen-decomposition, rotor
channel, phase margin, usage) and writing, and the peak RSS (``resource.getrusage``).

Before that it compares ways of producing the closed-loop matrices on ``--matrix-samples``
samples: ``Function.map`` of the models' interpreted ``abcd`` (what ``BatchEvaluator`` does,
closed and broken loop), the same with ``map(N, "thread", 2)``, and the compiled C function of
:class:`~swashlab.design.robustness.sweep.SweepEvaluator`; and times ``BatchEvaluator.evaluate`` on
``--batch-samples`` samples for reference.

``--ratio-samples`` prints the issue-13 ratios measured in one run, CPU and wall: the engine
(matrices + every metric) against a bare ``numpy.linalg.eig`` of the same matrices, one thread,
interleaved, the best of ``--repeat`` and the median of the pairs' ratios (robust to a
loaded machine); the same two with a 2-thread pool over 4096-sample chunks on
``--threads-samples`` samples (e.g. 1000000), in ``--repeat`` interleaved blocks whose
matrices are made one block at a time; the python-control loop
(``bench_batch_metrics.python_control_loop``, bandwidth and peak only) on ``--control-samples``
of the same systems against the engine. It runs on an older checkout
too (``PYTHONPATH`` mapping ``swashlab`` to it), which gives the before figures. ``--sweep``
names another sweep file (e.g. a copy of ``studies/`` whose study has a result). The last line
sums up the three ratios of issue 13::

    python benchmarks/bench_sweep.py --samples 0 --matrix-samples 0 --batch-samples 0 \
        --ratio-samples 20000 --threads-samples 1000000 --control-samples 100 --repeat 7
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.robustness.sweep import (
    SweepEvaluator,
    load_sweep,
    run_sweep,
    sample_unit,
    scale_unit,
)

SWEEP = Path(__file__).resolve().parent.parent / "studies" / "robust-sweep.toml"


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _timed(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def compare_matrices(sweep, n: int) -> None:
    d = sweep.design
    batch = BatchEvaluator(d.kind, d.structure, d.params, d.controller, sweep.variables)
    u = next(sample_unit("sobol", len(sweep.variables), n, seed=1, chunk=n))
    values = scale_unit(u, sweep.low, sweep.high)
    p = batch.parameter_matrix(values)
    serial = [m.abcd.map(n) for m in (batch.model, batch.broken)]
    threaded = [m.abcd.map(n, "thread", 2) for m in (batch.model, batch.broken)]

    def run(maps) -> None:
        for f in maps:
            [np.asarray(x) for x in f(p)]

    fast = SweepEvaluator(d, sweep.variables)
    state = "loaded" if fast.compiled else "NOT compiled: " + fast.function.reason
    rows = [
        ("Function.map (interpreted, closed + broken loop)", _timed(lambda: run(serial))),
        ('Function.map(N, "thread", 2)', _timed(lambda: run(threaded))),
        (
            f"compiled C ({state})",
            _timed(lambda: fast.matrices(values)),
        ),
    ]
    print(f"matrix generation, {n} samples:")
    for label, seconds in rows:
        print(f"  {label:55s} {seconds / n * 1e6:8.2f} µs/sample")


def time_batch(sweep, n: int) -> None:
    d = sweep.design
    batch = BatchEvaluator(d.kind, d.structure, d.params, d.controller, sweep.variables)
    u = next(sample_unit("sobol", len(sweep.variables), n, seed=2, chunk=n))
    values = scale_unit(u, sweep.low, sweep.high)
    t = time.perf_counter()
    batch.evaluate(values)
    seconds = time.perf_counter() - t
    print(f"BatchEvaluator.evaluate, {n} samples: {seconds / n * 1e6:.1f} µs/sample (reference)")


def _clock(fn) -> tuple[float, float]:
    """(wall, CPU) seconds of ``fn()``."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def _chunks(values: np.ndarray, chunk: int = 4096) -> list[np.ndarray]:
    return [values[i : i + chunk] for i in range(0, values.shape[0], chunk)]


def _eig_only(a: np.ndarray) -> None:
    """A bare ``numpy.linalg.eig`` of a stack (results dropped, so 10⁶ of them fit)."""
    np.linalg.eig(a)


def threads_ratio(sweep, engine, m: int, blocks: int) -> float:
    """Engine / bare eig with a 2-thread pool over 4096-sample chunks of ``m`` samples, wall.

    The samples go in ``blocks`` blocks, each timed bare eig then engine (interleaved, so that
    a change of the machine's load hits both); the matrices of a block are made before its
    eig is timed and dropped after (one block's matrices in memory, not 10⁶ of them).
    """
    u = next(sample_unit("sobol", len(sweep.variables), m, seed=2, chunk=m))
    values = scale_unit(u, sweep.low, sweep.high)
    t_eig = t_eng = 0.0
    pairs = []
    size = -(-m // max(blocks, 1))
    with ThreadPoolExecutor(max_workers=2) as pool:
        for i in range(0, m, size):
            vals = _chunks(values[i : i + size])
            mats = [engine.fast.matrices(v)["A"] for v in vals]
            e, _ = _clock(lambda mats=mats: list(pool.map(_eig_only, mats)))
            del mats
            g, _ = _clock(lambda vals=vals: [None for _ in pool.map(engine, vals)])
            t_eig, t_eng = t_eig + e, t_eng + g
            pairs.append(g / e)
    print(
        f"  2 threads, {m} samples in {len(pairs)} interleaved blocks, wall: bare eig "
        f"{t_eig:.1f} s ({t_eig / m * 1e6:.1f} µs/sample), engine {t_eng:.1f} s "
        f"({t_eng / m * 1e6:.1f} µs/sample): engine/eig {t_eng / t_eig:.2f} (sums); "
        f"median of the blocks {np.median(pairs):.2f}; peak RSS {_peak_rss_mb():.0f} MB"
    )
    return t_eng / t_eig


def ratios(sweep, n: int, n_threads: int, n_control: int, repeat: int) -> None:
    """Engine / bare eig (1 and 2 threads) and python-control loop / engine, in one run."""
    from threadpoolctl import threadpool_limits

    from swashlab.design.robustness.sweep.engine import Engine

    try:
        from swashlab.design.analysis import kernels

        state = "compiled kernels" if kernels.available() else "numpy (" + kernels.reason() + ")"
    except ImportError:
        state = "numpy (no kernels module: the code before issue 13)"
    engine = Engine(sweep, "fast")
    fast = engine.fast
    u = next(sample_unit("sobol", len(sweep.variables), n, seed=1, chunk=n))
    values = scale_unit(u, sweep.low, sweep.high)
    A = fast.matrices(values)["A"]
    load = os.getloadavg()[0]
    print(f"\nratios in one run ({state}; load average {load:.2f} on {os.cpu_count()} CPUs)")
    summary = {}
    with threadpool_limits(1):
        engine(values[:256])  # warm-up
        eig, eng = [], []
        for _ in range(repeat):
            eig.append(_clock(lambda: np.linalg.eig(A)))
            eng.append(_clock(lambda: engine(values)))
        for k, label in ((1, "CPU"), (0, "wall")):
            e = min(x[k] for x in eig)
            g = min(x[k] for x in eng)
            pair = np.array([b[k] / a[k] for a, b in zip(eig, eng, strict=True)])
            summary.setdefault("one", np.median(pair))  # CPU first
            print(
                f"  1 thread, {n} samples, {label}: bare eig {e / n * 1e6:.1f} µs/sample, "
                f"engine {g / n * 1e6:.1f} µs/sample: engine/eig {g / e:.2f} (best/best); "
                f"median of the {repeat} interleaved pairs {np.median(pair):.2f} "
                f"(quartiles {np.percentile(pair, 25):.2f}-{np.percentile(pair, 75):.2f})"
            )
        per_sample = min(x[1] for x in eng) / n  # CPU: robust to the machine's load
        if n_threads:
            summary["two"] = threads_ratio(sweep, engine, n_threads, max(repeat, 2))
    if n_control:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import warnings

        from bench_batch_metrics import python_control_loop

        m = fast.matrices(values[:n_control])
        row = fast.rows["x_R"]
        b, c, d = m["b"], -m["C"][:, row, :], -m["d"][:, row]  # positive DC gain for control
        omega = np.logspace(-1, 4, 400)
        pairs, loop_cpu = [], []
        with warnings.catch_warnings(), threadpool_limits(1):
            warnings.simplefilter("ignore")
            for _ in range(max(1, min(repeat, 3))):  # each loop beside an engine run: drift-free
                _, eng_cpu = _clock(lambda: engine(values))
                _, cpu = _clock(lambda: python_control_loop(m["A"], b, c, d, omega))
                loop_cpu.append(cpu / n_control)
                pairs.append(loop_cpu[-1] / (eng_cpu / n))
        summary["control"] = float(np.median(pairs))
        print(
            f"  python-control loop, {n_control} of the same systems, {len(pairs)} times, each "
            f"beside an engine run: {np.median(loop_cpu) * 1e6:.0f} µs/sample; loop/engine "
            f"median {summary['control']:.0f}x (pairs {', '.join(f'{x:.0f}' for x in pairs)}; "
            f"CPU, one BLAS thread; the engine best of above: {per_sample * 1e6:.1f} µs/sample)"
        )
    parts = [f"engine/eig 1 thread {summary['one']:.2f} (target <= 1.5)"]
    if "two" in summary:
        parts.append(f"2 threads {n_threads} samples {summary['two']:.2f} (<= 1.6)")
    if "control" in summary:
        parts.append(f"python-control/engine {summary['control']:.0f}x (>= 1000)")
    print("issue-13 ratios: " + "; ".join(parts))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--engine", choices=("fast", "batch"), default="fast")
    parser.add_argument("--chunk", type=int, default=4096)
    parser.add_argument("--matrix-samples", type=int, default=16384)
    parser.add_argument("--batch-samples", type=int, default=4096)
    parser.add_argument("--keep", type=Path, default=None, help="results folder to keep")
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="sweep file")
    parser.add_argument("--ratio-samples", type=int, default=0, help="engine/eig batch (0: off)")
    parser.add_argument("--threads-samples", type=int, default=100_000)
    parser.add_argument("--control-samples", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    try:
        sweep = load_sweep(args.sweep)
        sweep = sweep.with_samples(args.samples) if args.samples else sweep
    except ValueError as exc:
        print(f"bench_sweep: {exc}", file=sys.stderr)
        return 2
    print(
        f"{args.sweep.name}: {sweep.design.kind} ({sweep.design.structure.key}), "
        f"{len(sweep.variables)} parameters, {args.samples} samples, engine {args.engine}, "
        f"{args.threads} thread(s), chunk {args.chunk}"
    )
    if args.matrix_samples:
        compare_matrices(sweep, args.matrix_samples)
    if args.batch_samples:
        time_batch(sweep, args.batch_samples)
    if args.ratio_samples:
        ratios(sweep, args.ratio_samples, args.threads_samples, args.control_samples, args.repeat)
    if not args.samples:
        return 0
    rss_before = _peak_rss_mb()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        summary = run_sweep(
            sweep,
            progress=False,
            engine=args.engine,
            chunk=args.chunk,
            threads=args.threads,
            results_dir=out,
        )
        size = (out / "samples.parquet").stat().st_size / 1e6
    t = summary["timing"]
    rows = summary["sweep"]["rows"]
    per = {k: v / rows * 1e6 for k, v in t["metrics_split_seconds"].items()}
    print(
        f"\nrun_sweep: {rows} rows in {t['seconds']:.1f} s wall ({t['cpu_seconds']:.1f} s CPU), "
        f"{t['us_per_sample']:.1f} µs/sample; "
        f"summary + plots {t['total_seconds'] - t['seconds']:.1f} s"
    )
    print(
        f"  matrices (compiled={summary['engine']['compiled_matrices']}): "
        f"{t['matrices_seconds']:.2f} s ({t['matrices_seconds'] / rows * 1e6:.2f} µs/sample)"
    )
    print(
        f"  metrics: {t['metrics_seconds']:.1f} s "
        f"({t['metrics_seconds'] / rows * 1e6:.1f} µs/sample)"
        + (": " + ", ".join(f"{k} {v:.1f}" for k, v in per.items()) + " µs/sample" if per else "")
    )
    print(f"  writing samples.parquet ({size:.0f} MB): {t['write_seconds']:.1f} s")
    print(f"  peak RSS {_peak_rss_mb():.0f} MB (before the sweep {rss_before:.0f} MB)")
    print(f"  stable {summary['stable_fraction']:.4%}, yield {summary['yield']['fraction']:.4%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
