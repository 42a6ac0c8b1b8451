"""Repeated ``kill -9`` + resume of one study (tests/study/test_kills.py's, with more kills):
restart times, where the kills landed, and whether the end equals the uninterrupted run.

    python benchmarks/bench_kills.py [--kills 20] [--storage journal|postgres] [--seed 12]

Each run of ``study run`` is forked by tests/study/killpoints.py and SIGKILLs itself at a storage
write the seed picks; then the study is resumed to its end. ``--storage postgres`` starts a real
server (tests/conftest.py's) and stops it. Prints, per kill, the write it died in, the restart's
time to its first storage write (a stall on a dead lock shows here), its wall time and the trial
states it left; then whether the completed count never decreased, nothing is RUNNING and the
completed trials equal the uninterrupted run's trial for trial (test_kills.check).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


sys.path.insert(0, str(ROOT / "tests" / "study"))
from bench_workers import _load, postgres_server  # noqa: E402  (benchmarks/: the script's folder)

kit = _load("test_kills", ROOT / "tests" / "study" / "test_kills.py")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--storage", choices=("journal", "postgres"), default="journal")
    parser.add_argument("--seed", type=int, default=12)
    args = parser.parse_args()
    backend = "postgresql" if args.storage == "postgres" else "journal"
    print(f"load average at start: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp, postgres_server(backend == "postgresql") as server:
        tmp = Path(tmp)
        storage = server.create_database("kills") if server else ""
        started = time.perf_counter(), time.process_time()
        (ref,) = kit.drive([[str(kit.write_study(tmp / "ref", trials=kit.BUDGET)), 0, "x"]])
        runs = kit.kill_and_resume(tmp / "killed", storage, backend, args.kills, args.seed)
        wall = time.perf_counter() - started[0]
        for k, r in enumerate(runs):
            print(
                f"run {k:2d}: kill at write {r['at']:3d} {r['mode']:6s} -> {r['end']:8s} "
                f"in {r.get('killed_in', '-'):22s} first write {r.get('first_write_s', 0):5.2f}"
                f" s, run {r['seconds']:5.1f} s, mid-batch {r['mid_batch']:2d}, "
                f"mid-trial {r['mid_trial']}, states {r['states']}"
            )
        killed = runs[:-1]
        firsts = sorted(r["first_write_s"] for r in runs if "first_write_s" in r)
        print(
            f"{backend}: {len(killed)} kills, {sum(r['mid_batch'] > 0 for r in killed)} "
            f"mid-batch, {sum(r['mid_trial'] > 0 for r in killed)} mid-trial; restart to "
            f"first write max {firsts[-1]:.2f} s, median {firsts[len(firsts) // 2]:.2f}"
            f" s; uninterrupted run {ref['seconds']:.1f} s; all {wall:.0f} s wall"
        )
        kit.check(tmp / "killed", storage, runs, tmp / "ref")
        print("check passed: never decreased, none RUNNING, trial for trial = uninterrupted")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
