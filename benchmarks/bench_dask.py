"""Sweep throughput on threads and on a Dask ``LocalCluster`` of 1 and 2 worker processes.

Run from the repository root (needs ``pip install ".[dask]"``)::

    python benchmarks/bench_dask.py [--samples 20000] [--chunk 1024]

The sweep is ``studies/robust-sweep.toml``'s (the 13-state 3-mass closed loop, six rotor
parameters, Sobol) with the best max-bandwidth-extended design given inline, so no study has to
run first. It times, one after the other in one process: ``run_sweep`` with 1 and 2 threads,
then for N = 1, 2 a LocalCluster of N single-thread worker processes (its start-up and the
workers' first import timed apart) and ``run_sweep(dask=address)`` on it. It prints samples/s,
the scaling efficiency (rate with 2 / (2 × rate with 1)), the client's own cost per row
(writing the parts and accumulating, which one client does for the whole cluster) and an
estimate of a 10⁸-sample sweep on 100 such machines, with its assumptions.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

from swashlab.design.robustness.sweep import Sweep, run_sweep

SWEEP = {
    "sweep": {"name": "bench-dask", "seed": 1, "samples": 20000, "sampler": "sobol"},
    "design": {
        "kind": "3mass",
        "values": {
            "K_ls": 0.593436,
            "K_P": 0.076175,
            "K_I": 0.103142,
            "f2_f1": 0.772942,
            "K_vR": 0.0172953,
            "K_pL": 3.2969e-10,
        },
        "structure": {
            "sca": "PI",
            "feedback_actuator": "servo",
            "rotor_velocity_feedback": True,
            "pressure_feedback": True,
        },
    },
    "ranges": {
        "blade_mass": {"pct": 30},
        "blade_stiffness": {"pct": 30},
        "blade_damping": {"pct": 30},
        "swashplate_mass": {"pct": 20},
        "swashplate_stiffness": {"pct": 20},
        "swashplate_damping": {"pct": 20},
    },
    "constraints": [
        {"metric": "peak_db", "output": "x_R", "max": 1.0},
        {"metric": "phase_margin_deg", "min": 45.0},
    ],
}


def _warm() -> int:
    import swashlab.design.robustness.sweep.cluster  # noqa: F401

    return os.getpid()


def _timed_run(sweep: Sweep, chunk: int, **how) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        summary = run_sweep(sweep, progress=False, chunk=chunk, results_dir=Path(tmp), **how)
        return time.perf_counter() - t, summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--chunk", type=int, default=1024)
    args = parser.parse_args(argv)
    from distributed import Client, LocalCluster

    sweep = Sweep.from_dict(SWEEP).with_samples(args.samples)
    rows = args.samples + 1
    print(f"{rows} rows, chunk {args.chunk}, load average {os.getloadavg()[0]:.1f} at start")
    _timed_run(sweep.with_samples(2 * args.chunk), args.chunk)  # imports, compiled matrices
    rates: dict[str, float] = {}
    client_us = []
    for threads in (1, 2):
        seconds, summary = _timed_run(sweep, args.chunk, threads=threads)
        rates[f"threads {threads}"] = rows / seconds
        print(f"threads {threads}: {seconds:6.1f} s, {rows / seconds:8.0f} samples/s")
    for n in (1, 2):
        t = time.perf_counter()
        with LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster:
            started = time.perf_counter() - t
            with Client(cluster, set_as_default=False) as client:
                client.run(_warm)
                warmed = time.perf_counter() - t - started
                seconds, summary = _timed_run(sweep, args.chunk, dask=cluster.scheduler_address)
        tm = summary["timing"]
        client_us.append(tm["write_seconds"] / rows * 1e6)
        rates[f"dask {n}"] = rows / seconds
        print(
            f"dask {n} worker(s): {seconds:6.1f} s, {rows / seconds:8.0f} samples/s "
            f"(cluster start {started:.1f} s, workers' first import {warmed:.1f} s, "
            f"client writing {tm['write_seconds']:.2f} s)"
        )
    efficiency = rates["dask 2"] / (2 * rates["dask 1"])
    print(f"scaling efficiency, dask 2 vs 1 worker: {efficiency:.2f}")
    print(f"dask 2 workers / threads 2: {rates['dask 2'] / rates['threads 2']:.2f}")
    print(f"threads 2 vs 1: {rates['threads 2'] / (2 * rates['threads 1']):.2f}")
    per_machine = rates["dask 2"]
    write_us = max(client_us)
    total = 1e8
    compute = total / (100 * per_machine)
    writing = total * write_us * 1e-6
    print(
        f"10^8 samples on 100 such machines (2 workers each, this rate, perfect scaling across "
        f"machines): compute {compute / 60:.1f} min; the one client writes the parts at "
        f"{write_us:.1f} µs/row = {writing / 60:.1f} min, overlapped with compute -> "
        f"about {max(compute, writing) / 60:.1f} min plus start-up"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
