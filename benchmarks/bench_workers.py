"""Study workers on one storage: search trials/s with 1 and 2 workers (journal file), the
storage's own cost per trial (PostgreSQL against the journal), and repeated kill -9 + resume.

    python benchmarks/bench_workers.py [--trials 256] [--kills 20] [--postgres]

The study is tests/study/test_workers.py's small 2-mass study (TPE, batches of 16). Trials/s is
counted from the first trial's start to the last trial's end in the storage (process start-up
excluded). ``--postgres`` starts a real server (tests/conftest.py's) for the overhead and kills.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import importlib.util
import itertools
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna

from swashlab.design.optimise.storage import SLOT_ATTR, StorageSpec, open_storage

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def postgres_server(wanted: bool) -> Iterator[Any]:
    """A real PostgreSQL server (tests/conftest.py's) for the block, stopped after; None if not
    ``wanted``."""
    if not wanted:
        yield None
        return
    conftest = _load("swashlab_test_conftest", ROOT / "tests" / "conftest.py")
    server = conftest.PostgresServer(conftest.postgres_bin())
    try:
        yield server
    finally:
        server.stop()


kit = _load("test_workers", ROOT / "tests" / "study" / "test_workers.py")
SWASHLAB = [str(Path(sys.executable).parent / "swashlab")]


def trials_per_second(folder: Path, workers: int, trials: int, storage: str = "") -> float:
    study = kit.write_study(folder, storage, trials=trials)
    procs = [
        subprocess.Popen(
            [*SWASHLAB, "study", "worker", str(study), "--slot", str(k)], stdout=subprocess.DEVNULL
        )
        for k in range(workers)
    ]
    for p in procs:
        assert p.wait() == 0
    done = [t for t in kit.trials_of(folder, storage) if t.state.name == "COMPLETE"]
    assert len(done) == trials
    span = max(t.datetime_complete for t in done) - min(t.datetime_start for t in done)
    return trials / span.total_seconds()


def storage_ms_per_trial(storage_url: str, folder: Path, count: int = 200) -> float:
    """One trial's storage work as a worker does it (ask, slot attribute, two user attributes,
    tell), with a constant objective: the storage's own cost."""
    storage = open_storage(StorageSpec(storage_url, folder / "overhead.log"))
    study = optuna.create_study(storage=storage, study_name="overhead", load_if_exists=True)
    dist = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
    started = time.perf_counter()
    for _ in range(count):
        t = study.ask(dist)
        study._storage.set_trial_system_attr(t._trial_id, SLOT_ATTR, 0)
        t.set_user_attr("constraints", [-1.0])
        t.set_user_attr("stable", True)
        study.tell(t, 1.0)
    return 1e3 * (time.perf_counter() - started) / count


def kills(folder: Path, count: int, storage: str = "", seed: int = 1) -> dict:
    """``count`` kill -9s of ``study run`` at random points, each followed by a resume."""
    study = kit.write_study(folder, storage)
    rng = random.Random(seed)
    completed, killed = [0], 0
    for _ in range(count):
        proc = subprocess.Popen(
            [*SWASHLAB, "study", "run", str(study), "--no-progress"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while proc.poll() is None:  # a random point once this run has told a trial
            trials = kit.searched(kit.trials_of(folder, storage))
            if sum(t.state.name == "COMPLETE" for t in trials) > completed[-1]:
                break
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 2.0))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed += 1
        proc.wait()
        trials = kit.searched(kit.trials_of(folder, storage))
        completed.append(sum(t.state.name == "COMPLETE" for t in trials))
    started = time.monotonic()
    subprocess.run(
        [*SWASHLAB, "study", "run", str(study), "--no-progress"], check=True, capture_output=True
    )
    final_s = time.monotonic() - started
    trials = kit.searched(kit.trials_of(folder, storage))
    return {
        "completed_after_each_kill": completed[1:],
        "never_decreased": all(b >= a for a, b in itertools.pairwise(completed)),
        "runs_killed": killed,
        "final_resume_s": final_s,
        "states": dict(collections.Counter(t.state.name for t in trials)),
        "params": sorted(tuple(t.params.values()) for t in trials if t.state.name == "COMPLETE"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=256)
    parser.add_argument("--kills", type=int, default=0)
    parser.add_argument("--postgres", action="store_true")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        one = trials_per_second(tmp / "w1", 1, args.trials)
        two = trials_per_second(tmp / "w2", 2, args.trials)
        print(
            f"journal: 1 worker {one:.1f} trials/s, 2 workers {two:.1f} trials/s "
            f"(scaling efficiency {two / one / 2:.0%} on {os.cpu_count()} cores)"
        )
        print(f"journal storage cost: {storage_ms_per_trial('', tmp):.1f} ms/trial")
        with postgres_server(args.postgres) as server:
            if server:
                url = server.create_database("bench")
                print(f"postgresql storage cost: {storage_ms_per_trial(url, tmp):.1f} ms/trial")
            if args.kills:
                reference = kills(tmp / "ref", 0)["params"]
                got = kills(tmp / "killed", args.kills)
                same = got.pop("params") == reference
                print(f"journal, {args.kills} kills: {got}; search = uninterrupted: {same}")
                if server:
                    url = server.create_database("kills")
                    got = kills(tmp / "pgkilled", args.kills, url)
                    same = got.pop("params") == reference
                    print(f"postgresql, {args.kills} kills: {got}; search = uninterrupted: {same}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
