"""Sweeps on a real ``distributed.LocalCluster`` (2 worker processes, stopped by the tests):
the same rows and summary as the threaded run, a killed worker, an interrupted run resumed, and
a scheduler that does not answer."""

import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import distributed
import numpy as np
import pyarrow.parquet as pq
import pytest
from test_sweep import SWASHLAB, sweep_text, write

from swashlab.design.robustness.sweep import load_sweep, run_sweep
from swashlab.models.errors import BadInput

SAMPLES, CHUNK = 1000, 64  # 16 chunks: 65, 14 × 64 and 40 rows
CHUNKS = 16


def _warm(dask_worker=None) -> int:
    import swashlab.design.robustness.sweep.cluster  # noqa: F401  (the first chunk's import)

    return os.getpid()


@pytest.fixture(scope="module")
def cluster():
    import logging

    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,
    ) as c:
        with distributed.Client(c, set_as_default=False) as client:
            client.run(_warm)
            yield c, client


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The threaded run (2 threads) of the sweep every test here runs."""
    folder = tmp_path_factory.mktemp("dask")
    sweep = load_sweep(write(folder, sweep_text(samples=SAMPLES)))
    summary = run_sweep(
        sweep, progress=False, chunk=CHUNK, threads=2, results_dir=folder / "threads"
    )
    return sweep, summary, pq.read_table(folder / "threads" / "samples.parquet")


def _same_run(summary: dict) -> dict:
    """The summary without what says how and when it ran (timing, threads or cluster)."""
    out = {k: v for k, v in summary.items() if k not in ("timing", "provenance")}
    out["engine"] = {k: v for k, v in summary["engine"].items() if k not in ("threads", "dask")}
    return out


def _check_same(folder: Path, reference) -> dict:
    _, expected_summary, expected = reference
    table = pq.read_table(folder / "samples.parquet")
    assert table.column("sample").to_pylist() == list(range(SAMPLES + 1))  # each exactly once
    assert table.schema.equals(expected.schema) and table.equals(expected)  # float64, identical
    stored = json.loads((folder / "summary.json").read_text())
    assert _same_run(stored) == _same_run(json.loads(json.dumps(expected_summary)))
    assert 0 < stored["yield"]["count"] < SAMPLES
    assert not (folder / "samples.parts").exists() and not list(folder.glob("*.tmp"))
    return stored


def test_a_dask_sweep_writes_the_threaded_runs_rows_and_summary(tmp_path, cluster, reference):
    c, _ = cluster
    sweep = reference[0]
    summary = run_sweep(
        sweep, progress=False, chunk=CHUNK, results_dir=tmp_path, dask=c.scheduler_address
    )
    stored = _check_same(tmp_path, reference)
    assert stored["engine"]["dask"] == {
        "address": c.scheduler_address,
        "scheduler": c.scheduler_address,
        "workers": 2,
        "threads": 2,
    }
    assert stored["engine"]["threads"] is None and summary["timing"]["chunks"] == CHUNKS
    assert summary["timing"]["metrics_seconds"] > 0  # the workers' time, added up


def test_an_interrupted_dask_sweep_resumes_on_threads(tmp_path, cluster, reference, monkeypatch):
    from swashlab.design.robustness.sweep import cluster as cluster_module

    c, _ = cluster
    sweep = reference[0]
    evaluated = cluster_module.evaluated

    def interrupted(*args):
        for k, item in enumerate(evaluated(*args)):
            if k == 5:
                raise KeyboardInterrupt
            yield item

    with monkeypatch.context() as m:
        m.setattr(cluster_module, "evaluated", interrupted)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(
                sweep, progress=False, chunk=CHUNK, results_dir=tmp_path, dask=c.scheduler_address
            )
    progress = json.loads((tmp_path / "samples.parts" / "progress.json").read_text())
    assert progress["chunks"] == 5 and not (tmp_path / "samples.parquet").exists()
    summary = run_sweep(sweep, progress=False, chunk=CHUNK, threads=2, results_dir=tmp_path)
    assert summary["timing"]["resumed_chunks"] == 5
    _check_same(tmp_path, reference)


def test_a_killed_worker_loses_and_doubles_no_row(tmp_path, cluster, reference):
    # the last test on the shared cluster: its killed worker need not be back for another
    c, client = cluster
    sweep = reference[0]
    pids = client.run(_warm)  # worker address -> its process (the nanny restarts a dead one)
    parts = tmp_path / "samples.parts"
    killed: dict = {}

    def kill_when_running() -> None:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not killed:
            done = len(list(parts.glob("part-*.parquet")))
            processing = client.processing()
            busy = [w for w, keys in processing.items() if keys and w in pids]
            if done >= 2 and busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.update(worker=busy[0], parts=done, tasks=len(processing[busy[0]]))
            time.sleep(0.01)

    watcher = threading.Thread(target=kill_when_running, daemon=True)
    watcher.start()
    summary = run_sweep(
        sweep, progress=False, chunk=CHUNK, results_dir=tmp_path, dask=c.scheduler_address
    )
    watcher.join(timeout=5)
    assert killed, "the watcher never saw a worker with a chunk in hand"
    assert 2 <= killed["parts"] < CHUNKS and killed["tasks"] >= 1  # mid-sweep, a chunk in its hands
    with pytest.raises(ProcessLookupError):
        os.kill(pids[killed["worker"]], 0)  # it is dead; Dask recomputed its chunks elsewhere
    _check_same(tmp_path, reference)
    assert summary["timing"]["chunks"] == CHUNKS and summary["timing"]["resumed_chunks"] == 0


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "address, problem",
    [
        ("tcp://127.0.0.1:CLOSED", "no Dask scheduler answered within 10 s"),
        ("local:0", "N must be 1.."),
        ("local:two", "expected local:N"),
        ("tcp://a b", "expected local:N or a scheduler address"),
    ],
)
def test_a_scheduler_that_does_not_answer_is_one_line_and_writes_nothing(
    tmp_path, address, problem, monkeypatch
):
    address = address.replace("CLOSED", str(_closed_port()))  # here: test ids equal on every worker
    path = write(tmp_path, sweep_text(samples=64))
    proc = subprocess.run(
        [SWASHLAB, "sweep", str(path), "--no-progress", "--dask", address],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and problem in lines[0], lines
    assert not (tmp_path / "results").exists()
    assert not proc.stdout
    # the refusal itself, past the interpreter's start (~15 s alone on this loaded machine); the
    # process above waited the real 10 s, here a 2 s wait is enough to be refused the same way
    from swashlab.design.robustness.sweep import cluster as cluster_module

    monkeypatch.setattr(cluster_module, "CONNECT_SECONDS", 2)
    sweep = load_sweep(path)
    started = time.monotonic()
    with pytest.raises(BadInput, match=problem.replace("within 10 s", "within 2 s")):
        run_sweep(sweep, progress=False, dask=address)
    assert time.monotonic() - started < 30
    assert not (tmp_path / "results").exists()


def test_local_n_starts_and_closes_its_own_cluster(tmp_path, reference):
    sweep = reference[0]
    summary = run_sweep(sweep, progress=False, chunk=CHUNK, results_dir=tmp_path, dask="local:1")
    assert summary["engine"]["dask"]["address"] == "local:1"
    assert summary["engine"]["dask"]["workers"] == 1
    _check_same(tmp_path, reference)
    scheduler = summary["engine"]["dask"]["scheduler"]
    with pytest.raises(OSError):  # closed again: nothing answers there any more
        distributed.Client(scheduler, timeout="2s", set_as_default=False)
    np.testing.assert_equal(summary["stable_count"], reference[1]["stable_count"])
