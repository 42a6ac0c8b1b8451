"""20 ``kill -9``s of one study at random points, on a journal file and on PostgreSQL (the
same runs, timed, are ``benchmarks/bench_kills.py``), each followed by a resume: the completed
count never decreases, no restart stalls on a dead lock, nothing stays RUNNING, and the final
search and record are the uninterrupted run's, trial for trial.

The kills are real SIGKILLs of real ``study run`` processes, at storage writes a fixed seed
picks (before a write, after it, or halfway through a journal line): tests/study/killpoints.py
forks each run from one process that imported swashlab once, so twenty restarts fit in a test
and a failure replays exactly. The uninterrupted reference runs the same way.
"""

import json
import random
import subprocess
import sys
from pathlib import Path

import pytest
from test_workers import assert_same_best, searched, trials_of, write_study

from swashlab.design.study.run import load_result

DRIVER = Path(__file__).with_name("killpoints.py")
BUDGET = 96
SPAN = {"journal": 100, "postgresql": 60}
"""Kill points: the k-th storage write of a run, k uniform in 1..SPAN (an uninterrupted search
writes about 780 times to a journal, 8 a trial, fewer counted calls on PostgreSQL; a restart
first fails and re-enqueues what the dead run left), so the kills land in the search: at
start-up, mid-batch or mid-trial."""
MODES = {"journal": ("before", "after", "torn"), "postgresql": ("before", "after")}
STALL_S = 10.0
"""A restart's first storage write comes later than this only when it waits on a lock (the
dead writer's; Optuna's own journal lock waits 30 s)."""


def schedule(seed: int, kills: int, backend: str) -> list[tuple[int, str]]:
    """``kills`` kill points (write number, mode), the same for every run of one seed."""
    rng = random.Random(seed)
    return [(rng.randint(1, SPAN[backend]), rng.choice(MODES[backend])) for _ in range(kills)]


def drive(runs: list) -> list[dict]:
    proc = subprocess.run(
        [sys.executable, str(DRIVER), json.dumps(runs)], capture_output=True, timeout=1800
    )
    assert proc.returncode == 0, proc.stderr.decode()[-3000:]
    return [json.loads(line) for line in proc.stdout.decode().splitlines()]


def drawn(trials) -> list:
    """The completed search trials in trial-number order: parameters and values, exactly."""
    done = [t for t in searched(trials) if t.state.name == "COMPLETE"]
    return [(t.params, t.values) for t in sorted(done, key=lambda t: t.number)]


def kill_and_resume(folder: Path, storage: str, backend: str, kills: int, seed: int = 12):
    """``kills`` killed runs of the study in ``folder`` on ``storage``, then one to its end."""
    study = write_study(folder, storage, trials=BUDGET)
    runs = drive([[str(study), at, mode] for at, mode in schedule(seed, kills, backend)])
    runs += drive([[str(study), 0, "after"]])  # the last resume, in a new process
    (folder / "runs.json").write_text(json.dumps(runs, indent=1))  # what each run did
    return runs


def check(folder: Path, storage: str, runs: list[dict], reference: Path) -> None:
    """What every kill sequence must end in (the test's and the benchmark's assertions)."""
    *killed, last = runs
    shown = [(r["at"], r["mode"], r["end"], r["states"]) for r in runs]  # a failure's message
    assert last["end"] == "exit 0", runs
    completed = [r["states"].get("COMPLETE", 0) for r in killed]
    assert completed == sorted(completed), shown  # the completed count never decreases
    assert all(r["end"] == "signal 9" for r in killed), shown  # none finished first
    assert completed[-1] < BUDGET, shown  # every kill in the search
    assert sum(r["mid_batch"] > 0 for r in killed) >= len(killed) // 2, shown
    first_writes = [r.get("first_write_s", 0.0) for r in runs]  # none if killed before it
    assert max(first_writes) < STALL_S, first_writes

    assert last["states"].get("RUNNING", 0) == 0 and last["states"].get("WAITING", 0) == 0
    assert last["states"]["COMPLETE"] == BUDGET
    want = drawn(trials_of(reference))
    assert len(want) == BUDGET
    assert drawn(trials_of(folder, storage)) == want  # trial for trial, float for float
    assert_same_best(load_result(folder / "results"), load_result(reference / "results"))


@pytest.fixture(scope="module")
def uninterrupted(uninterrupted_study) -> Path:
    """The study run to its end without a kill (journal file, tests/study/conftest.py; the
    same file and budget): the reference's folder."""
    return uninterrupted_study


@pytest.mark.parametrize(("backend", "kills"), [("journal", 20), ("postgresql", 20)])
def test_kills_and_resumes_end_in_the_uninterrupted_run(
    tmp_path, backend, kills, request, uninterrupted
):
    storage = request.getfixturevalue("pg_url") if backend == "postgresql" else ""
    runs = kill_and_resume(tmp_path, storage, backend, kills)
    check(tmp_path, storage, runs, uninterrupted)
