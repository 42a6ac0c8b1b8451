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
matrices are made one block at a time; and python-control loops on ``--control-samples`` of
the same systems against the engine (CPU, one BLAS thread, each loop run after an engine run,
the median of the pairs), with the largest relative differences of their numbers:

1. like-for-like, the loop's outputs: ``bench_batch_metrics.python_control_loop`` (x_R DC gain,
   ``control.bandwidth``, peak on a 400-point grid) against the engine asked for only those keys
   (``only=LOOP_KEYS``, no phase margin, no usage; skipped where ``SweepEvaluator`` lacks it);
2. like-for-like, the sweep's outputs: :func:`python_control_sweep_loop` (1. plus
   ``control.stability_margins`` of the loop broken at the valve and the five usage amplitudes
   at the loop's bandwidth) against the full engine;
3. the issue's loop of 1. against the full engine, which computes more than it;

and, first, for reference, the issue's loop against a bare ``numpy.linalg.eig`` of the same
batch: the ratio of an engine that did one numpy eig per sample and nothing else.

It runs on an older checkout too (``PYTHONPATH`` mapping ``swashlab`` to it), which gives the
before figures. ``--sweep`` names another sweep file (e.g. a copy of ``studies/`` whose study
has a result). The last line sums up the ratios of issue 13 (engine/eig, 1 and 2 threads; the
three python-control ratios, the like-for-like ones against the target)::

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
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.robustness.sweep import (
    SweepEvaluator,
    load_sweep,
    run_sweep,
    sample_unit,
    scale_unit,
)
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

SWEEP = Path(__file__).resolve().parent.parent / "studies" / "robust-sweep.toml"
TWO_PI = 2.0 * np.pi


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


LOOP_KEYS = ("x_R.dc_gain", "x_R.bandwidth_hz", "x_R.peak_db", "x_R.peak_hz")
"""The engine's keys of what ``bench_batch_metrics.python_control_loop`` computes."""


def python_control_sweep_loop(
    m: dict[str, np.ndarray],
    x_r: int,
    usage: dict[int, tuple[str, float]],
    omega: np.ndarray,
    usage_hz: float | None = None,
) -> dict[str, np.ndarray]:
    """Per system, with python-control, what the full engine returns (its keys).

    The x_R channel as ``python_control_loop`` (of −x_R, so ``x_R.dc_gain`` is −the engine's),
    ``phase_margin_deg`` of the loop broken at the valve and the ``sine.<key>`` usage
    amplitudes at the x_R bandwidth (or ``usage_hz``). ``m``: ``SweepEvaluator.matrices``;
    ``x_r`` its output row of x_R; ``usage`` maps an output row to its key and the factor
    from |G| to the amplitude (pilot amplitude [m], times the L/min conversion for Q_L).
    """
    import control

    rows = list(usage)
    factor = np.array([f for _, f in usage.values()])
    N = m["A"].shape[0]
    names = (*LOOP_KEYS, "phase_margin_deg", *(f"sine.{k}" for k, _ in usage.values()))
    out = {k: np.empty(N) for k in names}
    for i in range(N):
        a, b = m["A"][i], m["b"][i][:, None]
        x_r_sys = control.ss(a, b, -m["C"][i, x_r][None, :], -m["d"][i, x_r])
        dc = float(np.real(control.dcgain(x_r_sys)))
        bw = control.bandwidth(x_r_sys) / TWO_PI
        mag = np.abs(np.asarray(control.frequency_response(x_r_sys, omega).magnitude)).ravel()
        j = int(np.argmax(mag))
        b_brk, c_cmd, d_cmd = m["b_brk"][i], m["c_cmd"][i], m["d_cmd"][i]
        a_open = a - np.outer(b_brk, c_cmd) / (1.0 - d_cmd)
        _, pm, *_ = control.stability_margins(
            control.ss(a_open, -b_brk[:, None], c_cmd[None, :], -d_cmd)
        )
        outputs = control.ss(a, b, m["C"][i, rows], m["d"][i, rows][:, None])
        f = bw if usage_hz is None else usage_hz
        g = np.abs(np.asarray(control.evalfr(outputs, 2j * np.pi * f))).ravel() * factor
        row = (dc, bw, 20.0 * np.log10(mag[j] / abs(dc)), omega[j] / TWO_PI, pm, *g)
        for key, value in zip(names, row, strict=True):
            out[key][i] = value
    return out


def _open_loop_error(fast: SweepEvaluator, values: np.ndarray, m: dict, rows: int = 3) -> float:
    """Largest relative difference, on the first ``rows`` rows, between the open loop
    ``A − b_brk c_cmd/(1 − d_cmd)``, −b_brk, c_cmd, −d_cmd and the one ``_exact_margin`` builds
    from ``fast.broken.abcd``."""
    o = [s.name for s in fast.broken.outputs].index("x_v_cmd")
    i = [s.name for s in fast.broken.inputs].index("x_v_break")
    worst = 0.0
    for k in range(min(rows, values.shape[0])):
        p = fast.base.copy()
        p[fast.index] = values[k]
        a, b, c, d = (np.array(x, dtype=float) for x in fast.broken.abcd(p))
        ours = m["A"][k] - np.outer(m["b_brk"][k], m["c_cmd"][k]) / (1.0 - m["d_cmd"][k])
        for x, y in (
            (ours, a),
            (m["b_brk"][k], b[:, i]),
            (m["c_cmd"][k], c[o]),
            (m["d_cmd"][k], d[o, i]),
        ):
            scale = max(float(np.max(np.abs(y))), 1e-300)
            worst = max(worst, float(np.max(np.abs(np.asarray(x) - y))) / scale)
    return worst


def _rel(loop: np.ndarray, engine: np.ndarray) -> str:
    """Max |loop/engine − 1| over the rows both sides find finite (and how many differ)."""
    loop, engine = np.asarray(loop, dtype=float), np.asarray(engine, dtype=float)
    ok = np.isfinite(loop) & np.isfinite(engine)
    same = (np.isnan(loop) & np.isnan(engine)) | (np.isinf(loop) & (loop == engine))
    text = f"{np.max(np.abs(loop[ok] / engine[ok] - 1.0)):.1e}" if ok.any() else "n/a"
    return text + (
        f" ({np.sum(~ok & ~same)} rows finite on one side only)" if (~ok & ~same).any() else ""
    )


def _head(out: dict[str, np.ndarray], rows: int) -> dict[str, np.ndarray]:
    """The first ``rows`` rows of every array of ``out``."""
    return {k: np.asarray(v)[:rows] for k, v in out.items()}


def _paired(
    run_engine: Callable[[], Any], run_loop: Callable[[], Any], n: int, n_loop: int, reps: int
) -> tuple[list[float], list[float], list[float], Any, Any]:
    """CPU µs/sample of loop and engine, the loop/engine ratios, each loop run after an engine
    run (drift-free), and both sides' last results."""
    loop_us, engine_us, pairs = [], [], []
    for _ in range(reps):
        c = time.process_time()
        engine_out = run_engine()
        engine_us.append((time.process_time() - c) / n * 1e6)
        c = time.process_time()
        loop_out = run_loop()
        loop_us.append((time.process_time() - c) / n_loop * 1e6)
        pairs.append(loop_us[-1] / engine_us[-1])
    return loop_us, engine_us, pairs, engine_out, loop_out


def control_ratios(
    sweep, engine, values: np.ndarray, n_control: int, reps: int
) -> dict[str, float]:
    """python-control loops / the engine on the first ``n_control`` systems of ``values``.

    Keys: ``reference``, the issue's loop against a bare numpy.linalg.eig of the same batch;
    ``outputs``, the issue's loop against the engine asked for only the loop's outputs;
    ``sweep``, :func:`python_control_sweep_loop` against the full engine; ``control``, the
    issue's loop against the full engine (which computes more). CPU, one BLAS thread.
    """
    import inspect
    import warnings

    import control
    from threadpoolctl import threadpool_limits

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_batch_metrics import python_control_loop

    fast, n = engine.fast, values.shape[0]
    m = fast.matrices(values[:n_control])
    x_r = fast.rows["x_R"]
    b, c, d = m["b"], -m["C"][:, x_r, :], -m["d"][:, x_r]  # positive DC gain for control
    omega = np.logspace(-1, 4, 400)
    amplitude = getattr(fast, "usage_amplitude_m", 0.01)
    usage = {
        fast.rows[s]: (k, amplitude * (M3_PER_S_TO_L_PER_MIN if s == "Q_L" else 1.0))
        for s, k in fast.usage.items()
    }
    usage_hz = getattr(sweep, "usage_frequency_hz", None)
    x_r_systems = [
        control.ss(m["A"][i], b[i][:, None], c[i][None, :], d[i]) for i in range(n_control)
    ]
    summary = {}

    def issue_loop() -> tuple:
        return python_control_loop(m["A"], b, c, d, omega)

    def loop_agreement(eng: dict, loop: tuple) -> str:
        bw, pk, pf = loop
        dc = np.array([np.real(control.dcgain(g)) for g in x_r_systems])
        at = [
            control.evalfr(g, 2j * np.pi * f)
            for g, f in zip(x_r_systems, eng["x_R.peak_hz"], strict=True)
        ]
        exact = 20.0 * np.log10(np.abs(np.ravel(at)) / np.abs(dc))
        return (
            f"bandwidth {_rel(bw, eng['x_R.bandwidth_hz'])}, DC gain (of -x_R) "
            f"{_rel(-dc, eng['x_R.dc_gain'])}; peak on the loop's 400-point grid "
            f"{_rel(pk, eng['x_R.peak_db'])} in dB, {_rel(pf, eng['x_R.peak_hz'])} in Hz "
            f"(grid step {np.diff(np.log(omega))[0]:.1%}; python-control's |G| at the engine's "
            f"peak frequency: {_rel(exact, eng['x_R.peak_db'])} in dB)"
        )

    def report(label: str, key: str, result: tuple, agreement: str) -> None:
        loop_us, engine_us, pairs = result[:3]
        summary[key] = float(np.median(pairs))
        print(
            f"  {label}\n    loop {np.median(loop_us):.0f} µs/sample, engine "
            f"{np.median(engine_us):.1f} µs/sample: loop/engine median {summary[key]:.0f}x "
            f"(pairs {', '.join(f'{x:.0f}' for x in pairs)})\n"
            f"    agreement, max relative difference loop vs engine: {agreement}"
        )

    print(
        f"  python-control loops on {n_control} of the same systems, {reps} times, each run "
        f"after an engine run on the {n} (CPU, one BLAS thread):"
    )
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore")
        a = fast.matrices(values)["A"]
        report(
            "0. reference: the issue's loop vs a bare numpy.linalg.eig of the same batch (the "
            "ratio of an engine that did one numpy eig per sample and nothing else)",
            "reference",
            _paired(lambda: np.linalg.eig(a), issue_loop, n, n_control, reps),
            "none (eig alone computes no metric)",
        )
        if "only" in inspect.signature(fast.metrics).parameters:
            options = {"only": LOOP_KEYS, "margins": False, "usage": False, "chunk": n}
            fast.evaluate(values[:256], **options)  # warm-up
            before = dict(fast.seconds)
            result = _paired(
                lambda: fast.evaluate(values, **options), issue_loop, n, n_control, reps
            )
            stages = [k for k in fast.seconds if k not in ("matrices", "metrics")]
            stages = [k for k in stages if fast.seconds[k] != before.get(k)]
            report(
                "1. like-for-like, the loop's outputs: the issue's loop (x_R DC gain, bandwidth, "
                "grid peak) vs the engine asked for only those (stages run: "
                f"{', '.join(stages)})",
                "outputs",
                result,
                loop_agreement(_head(result[3], n_control), result[4]),
            )
        else:
            print("  1. the loop's outputs: skipped (this SweepEvaluator has no `only`)")
        result = _paired(
            lambda: engine(values),
            lambda: python_control_sweep_loop(m, x_r, usage, omega, usage_hz),
            n,
            n_control,
            reps,
        )
        eng, loop = _head(result[3], n_control), result[4]
        report(
            "2. like-for-like, the sweep's outputs: a loop computing the full engine's outputs "
            "(1. + phase margin at the valve, 5 usage amplitudes) vs the full engine",
            "sweep",
            result,
            ", ".join(
                [f"phase margin {_rel(loop['phase_margin_deg'], eng['phase_margin_deg'])}"]
                + [f"{k} {_rel(loop[k], eng[k])}" for k in loop if k.startswith("sine.")]
                + [f"bandwidth {_rel(loop['x_R.bandwidth_hz'], eng['x_R.bandwidth_hz'])}"]
                + [f"(open loop vs broken.abcd, 3 rows: {_open_loop_error(fast, values, m):.1e})"]
            ),
        )
        result = _paired(lambda: engine(values), issue_loop, n, n_control, reps)
        report(
            "3. the issue's loop (as 1.) vs the full engine, which computes more (phase margin, "
            "usage)",
            "control",
            result,
            loop_agreement(_head(result[3], n_control), result[4]),
        )
    return summary


def ratios(sweep, n: int, n_threads: int, n_control: int, repeat: int) -> None:
    """Engine / bare eig (1 and 2 threads) and python-control loops / engine, in one run."""
    from threadpoolctl import threadpool_limits

    from swashlab.design.robustness.sweep.engine import Engine

    try:
        from swashlab.design.analysis import kernels

        state = "compiled kernels" if kernels.available() else "numpy (" + kernels.reason() + ")"
    except ImportError:
        state = "numpy (no kernels module: the code before issue 13)"
    try:
        from swashlab.design.analysis import eigen

        state += "; engine's eig: " + (
            "Eigen (analysis/eigen.py)" if eigen.available() else f"numpy ({eigen.reason()})"
        )
    except ImportError:
        state += "; engine's eig: numpy (no eigen module)"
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
        if n_threads:
            summary["two"] = threads_ratio(sweep, engine, n_threads, max(repeat, 2))
    if n_control:
        summary |= control_ratios(sweep, engine, values, n_control, max(1, min(repeat, 3)))
    parts = [f"engine/eig 1 thread {summary['one']:.2f} (target <= 1.5)"]
    if "two" in summary:
        parts.append(f"2 threads {n_threads} samples {summary['two']:.2f} (<= 1.6)")
    names = (("outputs", "the loop's outputs"), ("sweep", "the sweep's outputs"))
    like = [f"{name} {summary[k]:.0f}x" for k, name in names if k in summary]
    if like:
        parts.append(f"python-control/engine like-for-like: {', '.join(like)} (>= 1000)")
    if "reference" in summary:
        parts.append(f"python-control/bare numpy eig {summary['reference']:.0f}x (reference)")
    if "control" in summary:
        parts.append(
            f"issue's loop/full engine {summary['control']:.0f}x (the engine computes more)"
        )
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
