"""Running a sweep: chunked (optionally threaded) evaluation, resumable, atomic files."""

from __future__ import annotations

import datetime as _dt
import itertools
import math
import platform
import time
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.progress import SILENT, Lines, Progress, as_progress, shown_value
from swashlab.design.robustness.sweep.accumulate import Accumulator, chunk_columns, parquet_schema
from swashlab.design.robustness.sweep.checkpoint import Parts, fingerprint, part_columns
from swashlab.design.robustness.sweep.engine import Engine
from swashlab.design.robustness.sweep.plots import (
    check_heatmap,
    default_heatmap,
    plot_heatmap,
    plot_histograms,
)
from swashlab.design.robustness.sweep.sampling import sample_unit, scale_unit
from swashlab.design.robustness.sweep.schema import UNITS
from swashlab.design.robustness.sweep.spec import Sweep
from swashlab.design.robustness.sweep.summary import (
    SAMPLES_FILE,
    SUMMARY_FILE,
    SUMMARY_METRICS,
    write_summary,
)
from swashlab.models.errors import BadInput

__all__ = ["run_sweep"]


def _percentiles(values: np.ndarray) -> dict[str, float]:
    v = values[~np.isnan(values)]
    if not v.size:
        return {"p5": math.nan, "p50": math.nan, "p95": math.nan, "count": 0}
    with np.errstate(invalid="ignore"):
        p = np.percentile(v, [5.0, 50.0, 95.0])
    p = np.where(np.isnan(p), np.inf, p)  # inf - inf between two infinite values
    return {"p5": float(p[0]), "p50": float(p[1]), "p95": float(p[2]), "count": int(v.size)}


def _evaluated(items: Iterator[tuple], engine: Engine, threads: int) -> Iterator[tuple]:
    """``(item, (metrics, fallbacks))`` in order; with ``threads`` > 1 a few chunks are in
    flight at once (numpy's LAPACK and ufunc loops and the compiled matrices release the GIL),
    with BLAS on one thread meanwhile: the pool uses the cores, BLAS does not as well."""
    if threads <= 1:
        for item in items:
            yield item, engine.evaluate(item[-1])
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with one_blas_thread(), ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append((item, pool.submit(engine.evaluate, item[-1])))
                if len(pending) > threads:
                    done, future = pending.popleft()
                    yield done, future.result()
            while pending:
                done, future = pending.popleft()
                yield done, future.result()
        finally:  # interrupted: do not start the queued chunks
            for _, future in pending:
                future.cancel()


def _same_rows(table, names, done: int, first: bool, m: int, values: np.ndarray) -> bool:
    """Does a stored part hold exactly these samples (numbers and parameter values)?"""
    sample = table.column("sample").to_numpy()
    stored = np.column_stack([table.column(n).to_numpy() for n in names])
    expected = np.arange(done + (0 if first else 1), done + 1 + m)
    return np.array_equal(sample, expected) and np.array_equal(stored, values)


def run_sweep(
    sweep: Sweep,
    *,
    progress: Progress | bool | None = None,
    heatmap: Sequence[str] | None = None,
    engine: str = "fast",
    chunk: int = 4096,
    threads: int = 1,
    results_dir: Path | None = None,
    dask: str | None = None,
) -> dict[str, Any]:
    """Run ``sweep``, write its samples, summary and plots; return the summary.

    Memory stays bounded: chunks of ``chunk`` samples are evaluated, written and dropped; only
    the columns the percentiles, histograms and heatmap need are kept (float64, N each).
    ``threads`` > 1 evaluates that many chunks concurrently.

    Resumable: each evaluated chunk is stored in ``<results>/samples.parts`` (see
    :mod:`.checkpoint`) as soon as it and all before it are done; a run interrupted (Ctrl-C, a
    kill) and started again replays the stored chunks of the same sweep instead of evaluating
    them, and writes the same ``samples.parquet`` and summary as an uninterrupted run.

    ``dask`` (``"local:N"`` or a scheduler address, :mod:`.cluster`) evaluates the chunks as
    tasks on a Dask cluster instead of threads; this process still writes every file, in chunk
    order, so the rows are the threaded run's. An address that does not answer is refused
    before anything is written.

    ``progress`` (a :class:`~swashlab.design.progress.Progress`; True: lines on stderr; None or
    False, the default: silent) hears one phase of chunks and, after every chunk, the samples
    done, samples/s, the stable share and the running worst cases (an ETA is the renderer's).
    """
    progress = _progress(progress)
    for label, value in (("chunk", chunk), ("threads", threads)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise BadInput(f"{label}: must be a positive integer, got {value!r}")
    hm = check_heatmap(sweep, heatmap) if heatmap is not None else default_heatmap(sweep)
    if dask is None:
        return _run(sweep, progress, hm, engine, chunk, threads, results_dir, None, None)
    from swashlab.design.robustness.sweep import cluster

    with cluster.connect(dask) as client:
        return _run(sweep, progress, hm, engine, chunk, threads, results_dir, client, dask)


def _progress(progress: Progress | bool | None) -> Progress:
    """``run_sweep``'s ``progress`` as a :class:`Progress` (a bool: lines on stderr or none)."""
    if isinstance(progress, bool):
        return Lines() if progress else SILENT
    return as_progress(progress)


def _shown(acc: Accumulator, rows: int, rate: float) -> dict[str, Any]:
    """What a chunk's progress line shows: samples done, their rate, the stable share of the
    drawn ones and the running worst cases (bandwidth [Hz], peak [dB], phase margin [°])."""
    drawn = max(rows - 1, 1)
    worst = acc.worst
    return {
        "samples": rows,
        "samples/s": rate,
        "stable": f"{acc.counts['stable'] / drawn:.2%}",
        "worst bandwidth": f"{shown_value(worst['min_bandwidth_hz'].value)} Hz",
        "worst peak": f"{shown_value(worst['max_peak_db'].value)} dB",
        "worst PM": f"{shown_value(worst['min_phase_margin_deg'].value)}°",
    }


def _run(
    sweep: Sweep,
    progress: Progress,
    hm: Any,
    engine: str,
    chunk: int,
    threads: int,
    results_dir: Path | None,
    client: Any,
    address: str | None,
) -> dict[str, Any]:
    """:func:`run_sweep` after its checks; ``client`` is a Dask client or None (threads)."""
    started = time.perf_counter()
    cpu_started = time.process_time()
    progress.note(f"sweep {sweep.name}: {sweep.row_count()} samples + nominal, {engine} engine")
    eng = Engine(sweep, engine)
    setup_seconds = time.perf_counter() - started
    info = sweep.plan.sweep
    n = sweep.row_count()
    names = sweep.variables
    low, high, nominal = sweep.low, sweep.high, sweep.nominal
    columns = eng.columns
    schema = parquet_schema(columns, names, info.precision)

    out_dir = results_dir or sweep.results_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = Parts(
        out_dir,
        fingerprint(sweep, engine=engine, compiled=eng.compiled, chunk=chunk, columns=columns),
        parquet_schema(columns, names, "float64"),
    )
    stored = parts.stored()

    def chunks() -> Iterator[tuple]:
        done = 0
        units = sample_unit(
            info.sampler, len(names), n, seed=info.seed, grid_points=info.grid_points, chunk=chunk
        )
        for index, u in enumerate(units):
            values = scale_unit(u, low, high)
            if index == 0:
                values = np.vstack([nominal[None, :], values])
            yield index, done, index == 0, u.shape[0], values
            done += u.shape[0]

    acc = Accumulator(sweep, columns, n, hm)
    fallbacks: dict[str, int] = {}
    write_seconds = 0.0
    total = resumed = resumed_rows = 0
    items = chunks()
    for item in items:  # the chunks an interrupted run stored: replayed, not evaluated
        index, done, first, m, values = item
        part = parts.read(index, m + first) if index < stored else None
        if part is None or not _same_rows(part[0], names, done, first, m, values):
            items = itertools.chain([item], items)
            break
        acc.add(done, first, m, values, part_columns(part[0]))
        for key, count in part[1].items():
            fallbacks[key] = fallbacks.get(key, 0) + count
        total = resumed = index + 1
        resumed_rows += m + first
    resume_seconds = time.perf_counter() - started - setup_seconds

    n_chunks = max(1, math.ceil(n / chunk))
    if resumed:
        progress.note(
            f"sweep {sweep.name}: resumed {resumed} of {n_chunks} chunks "
            f"({resumed_rows} samples) from {parts.folder.name}"
        )
    progress.phase(f"sweep {sweep.name}", n_chunks - resumed, "chunks")
    evaluating = time.perf_counter()
    rows = resumed_rows
    if client is None:
        evaluated = _evaluated(items, eng, threads)
    else:
        from swashlab.design.robustness.sweep import cluster

        worker_seconds: dict[str, float] = {}
        evaluated = cluster.evaluated(client, items, sweep, engine, worker_seconds)
    for (index, done, first, m, values), (out, fell_back) in evaluated:
        meets = acc.add(done, first, m, values, out)
        t = time.perf_counter()
        parts.write(
            index,
            chunk_columns(done, first, m, names, values, out, meets),
            fell_back,
            index + 1,
        )
        write_seconds += time.perf_counter() - t
        for key, count in fell_back.items():
            fallbacks[key] = fallbacks.get(key, 0) + count
        total = index + 1
        rows += m + first
        rate = (rows - resumed_rows) / max(time.perf_counter() - evaluating, 1e-9)
        progress.step(total - resumed, **_shown(acc, rows, rate))
    if client is not None:
        eng.seconds = worker_seconds
    progress.note(f"sweep {sweep.name}: writing {SAMPLES_FILE}, the summary and the plots")
    t = time.perf_counter()
    parts.assemble(out_dir / SAMPLES_FILE, schema, total)
    write_seconds += time.perf_counter() - t
    seconds = time.perf_counter() - started

    kept, kept_stable, counts, each_counts = acc.kept, acc.stable, acc.counts, acc.each
    worst, nominal_row, hm_params = acc.worst, acc.nominal, acc.hm_params
    stable_all = kept_stable
    percentiles = {k: _percentiles(np.where(stable_all, kept[k], np.nan)) for k in SUMMARY_METRICS}
    summary: dict[str, Any] = {
        "sweep": {
            "name": sweep.name,
            "description": info.description,
            "file": sweep.source,
            "file_sha256": sweep.file_hash,
            "sampler": info.sampler,
            "seed": info.seed,
            "grid_points": info.grid_points if info.sampler == "grid" else None,
            "samples": n,
            "rows": n + 1,
            "precision": info.precision,
            "plan": sweep.plan.to_dict(),
        },
        "design": {
            **sweep.origin,
            "kind": sweep.design.kind,
            "structure": sweep.design.structure.key,
            "layshaft_ratio": sweep.design.params.layshaft_ratio,
            "controller": sweep.design.controller.as_dict(),
        },
        "ranges": {
            name: {
                "low": lo,
                "high": hi,
                "nominal": float(nom),
                "unit": UNITS.get(name, ""),
            }
            for (name, (lo, hi)), nom in zip(sweep.ranges.items(), nominal, strict=True)
        },
        "statistics_over": "the drawn samples 1..N (sample 0, the nominal design, is apart)",
        "stable_fraction": counts["stable"] / n,
        "stable_count": counts["stable"],
        "yield": {
            "fraction": counts["meets"] / n,
            "count": counts["meets"],
            "constraints_from": sweep.constraints_from,
            "usage_frequency_hz": sweep.usage_frequency_hz,
            "constraints": [
                {
                    "constraint": c.label,
                    "min": c.min,
                    "max": c.max,
                    "fraction_satisfied": k / n,
                }
                for c, k in zip(sweep.constraints, each_counts, strict=True)
            ],
        },
        "worst_case": {k: w.to_dict() for k, w in worst.items()},
        "percentiles": percentiles,
        "nominal": nominal_row,
        "engine": {
            "name": engine,
            "compiled_matrices": eng.compiled,
            "compiled_reason": eng.reason,
            "chunk": chunk,
            "threads": threads if client is None else None,
            "dask": None if client is None else cluster.describe(client, address),
            "fallback_samples": (
                {k: fallbacks.get(k, 0) for k in eng.fast.fallbacks} if engine == "fast" else None
            ),
        },
        "timing": {
            "seconds": seconds,
            "cpu_seconds": time.process_time() - cpu_started,
            "us_per_sample": seconds / (n + 1) * 1e6,
            "setup_seconds": setup_seconds,
            "matrices_seconds": eng.seconds["matrices"],
            "metrics_seconds": eng.seconds["metrics"],
            "metrics_split_seconds": {
                k: v for k, v in eng.seconds.items() if k not in ("matrices", "metrics")
            },
            "write_seconds": write_seconds,
            "chunks": total,
            "resumed_chunks": resumed,
            "resume_seconds": resume_seconds,
        },
        "files": {"samples": SAMPLES_FILE, "summary": SUMMARY_FILE, "report": "summary.md"},
        "provenance": _provenance(),
    }
    progress.note(f"sweep {sweep.name}: {SAMPLES_FILE} written; drawing the histograms")
    plots = {"histograms": plot_histograms(out_dir / "histograms.png", kept, stable_all, summary)}
    if hm is not None:
        progress.note(f"sweep {sweep.name}: drawing the heatmap of {hm[0]}")
        path = plot_heatmap(
            out_dir, hm, kept[hm[0]], stable_all, hm_params[hm[1]], hm_params[hm[2]], summary
        )
        plots["heatmap"] = path.name
    summary["files"]["plots"] = plots
    summary["timing"]["total_seconds"] = time.perf_counter() - started
    write_summary(out_dir, summary)
    parts.remove()
    return summary


def _provenance() -> dict[str, Any]:
    versions = {}
    for package in ("swashlab", "casadi", "numpy", "scipy", "pyarrow"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {
        "versions": versions,
        "python": platform.python_version(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
