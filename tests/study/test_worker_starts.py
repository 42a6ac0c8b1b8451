"""Workers share the IPOPT starts (tasks in the storage) and write the record once (an atomic
claim): real processes on a real journal file and a real PostgreSQL server, tiny budgets.

The one-worker reference of a shared run is ``swashlab study run`` (one process, no sharing) on
a copy of the run's storage without the shared work (the starts' tasks and the claims): the
same completed search, so the same starts, each of which must give the same IPOPT result.
"""

import collections
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import optuna
import pytest
from test_workers import NAME, assert_same_best, finish, swashlab, trials_of, write_study

from swashlab.design.optimise.storage import SLOT_ATTR, Lease, StorageSpec, open_storage
from swashlab.design.optimise.tasks import Claim
from swashlab.design.study.run import load_result

FOUR_STARTS = {"starts = 2": "starts = 4"}
ROBUST = """
[robust]
vertices = true
samples = 0

[robust.ranges]
rotor_mass = 10.0
rotor_stiffness = 10.0
"""
ACCEPTANCE = """
[acceptance]
bandwidth_ratio_min = 0.95
collective_supply_pressure_min_mpa = 20.0
candidates = 2
"""
ROBUST_BUDGET = {**FOUR_STARTS, "max_iter = 100": "max_iter = 40"}
NO_POLISH = {'method = "optuna+ipopt"': 'method = "optuna-tpe"', "starts = 2\n": ""}


def spec_of(folder: Path, storage: str = "") -> StorageSpec:
    return StorageSpec(storage, folder / "results" / "optuna-journal.log")


_OPENED: dict[StorageSpec, object] = {}


def storage_of(folder: Path, storage: str = ""):
    """The test's one storage object per study storage (opening a database costs a connect)."""
    spec = spec_of(folder, storage)
    if spec not in _OPENED:
        _OPENED[spec] = open_storage(spec)
    return _OPENED[spec]


def shared_studies(folder: Path, storage: str = "") -> dict[str, optuna.Study]:
    """The storage's studies of shared work (``<name>/starts/...``, ``<name>/record/...``)."""
    st = storage_of(folder, storage)
    return {
        s.study_name: optuna.load_study(study_name=s.study_name, storage=st)
        for s in optuna.get_all_study_summaries(st)
        if s.study_name != NAME
    }


def start_tasks(folder: Path, storage: str = "") -> list[optuna.trial.FrozenTrial]:
    (tasks,) = [s for n, s in shared_studies(folder, storage).items() if "/starts/" in n]
    return tasks.get_trials(deepcopy=True)


def assert_starts_done_once(folder: Path, storage: str, count: int) -> list:
    tasks = start_tasks(folder, storage)
    complete = collections.Counter(t.params["start"] for t in tasks if t.state.name == "COMPLETE")
    assert complete == dict.fromkeys(range(count), 1), complete
    assert not [t for t in tasks if t.state.name in ("RUNNING", "WAITING")]
    return tasks


def assert_record_claimed_once(folder: Path, storage: str, outs: list[str]) -> None:
    claims = [s for n, s in shared_studies(folder, storage).items() if "/record/" in n]
    done = [c.user_attrs["done"] for c in claims if "done" in c.user_attrs]
    assert len(done) == 1, [c.user_attrs for c in claims]
    writers = [o for o in outs if "wrote the record" in o]
    assert len(writers) <= 1, outs  # study run --workers prints no worker line
    for out in outs:
        if "written by" in out:
            assert f"slot {done[0]['slot']} " in out and f"pid {done[0]['pid']}" in out


def shared_study(folder: Path, storage: str = "", tail: str = "", **extra) -> Path:
    """The small study of test_workers at 32 trials, ``tail`` appended (a [robust] table)."""
    study = write_study(folder, storage, trials=32, **extra)
    study.write_text(study.read_text() + tail)
    return study


def reference(folder: Path, storage: str, tmp: Path, tail: str = "", **extra) -> dict:
    """One process (``study run``) on a copy of the storage without the shared work."""
    copy = tmp / "reference"
    if storage:  # a database: copy the search study into a journal file
        source = storage_of(folder, storage)
        target = open_storage(spec_of(copy))
        optuna.copy_study(from_study_name=NAME, from_storage=source, to_storage=target)
    else:
        shutil.copytree(folder / "results", copy / "results")
        (copy / "results" / "result.json").unlink()
        target = open_storage(spec_of(copy))
        for name in shared_studies(copy):
            optuna.delete_study(study_name=name, storage=target)
    study = shared_study(copy, "", tail, **extra)
    finish(swashlab("study", "run", str(study), "--no-progress"))
    assert not shared_studies(copy)  # the one-process path shares nothing
    return load_result(copy / "results")


def assert_same_starts(record: dict, ref: dict) -> None:
    """Every start from the same point to the same IPOPT result (the optimiser's tolerance)."""
    mine, theirs = record["optimizer_status"]["ipopt"], ref["optimizer_status"]["ipopt"]
    assert len(mine["starts"]) == len(theirs["starts"]) >= 4
    for a, b in zip(mine["starts"], theirs["starts"], strict=True):
        assert a["start"] == b["start"]
        assert (a["status"], a["success"], a["reason"]) == (b["status"], b["success"], b["reason"])
        assert math.isclose(a["bandwidth_hz"], b["bandwidth_hz"], rel_tol=1e-9)
        for name, value in b["design"].items():
            assert math.isclose(a["design"][name], value, rel_tol=1e-7, abs_tol=1e-9)


def start_workers(study: Path, count: int) -> list[subprocess.Popen]:
    return [swashlab("study", "worker", str(study), "--slot", str(k)) for k in range(count)]


@pytest.mark.parametrize("backend", ["journal", "postgresql"])
def test_two_workers_run_every_start_once_and_write_one_record(tmp_path, backend, request):
    storage = request.getfixturevalue("pg_url") if backend == "postgresql" else ""
    study = shared_study(tmp_path, storage, **FOUR_STARTS)
    outs = [finish(p) for p in start_workers(study, 2)]
    assert sum("wrote the record" in o for o in outs) == 1, outs
    assert sum("the record was written by" in o for o in outs) == 1, outs
    tasks = assert_starts_done_once(tmp_path, storage, 4)
    assert all(t.user_attrs["result"]["status"] for t in tasks)  # status, x, bandwidth stored
    assert_record_claimed_once(tmp_path, storage, outs)
    searched = [t for t in trials_of(tmp_path, storage) if t.user_attrs.get("source") != "ipopt"]
    assert sum(t.state.name == "COMPLETE" for t in searched) == 32
    assert sum(t.user_attrs.get("source") == "ipopt" for t in trials_of(tmp_path, storage)) == 1
    record = load_result(tmp_path / "results")
    ref = reference(tmp_path, storage, tmp_path, **FOUR_STARTS)
    assert_same_starts(record, ref)
    assert_same_best(record, ref)


@pytest.mark.parametrize("backend", ["journal", "postgresql"])
def test_kill_minus_nine_of_the_worker_holding_a_start_retries_it(tmp_path, backend, request):
    storage = request.getfixturevalue("pg_url") if backend == "postgresql" else ""
    study = shared_study(tmp_path, storage, **FOUR_STARTS)
    procs = start_workers(study, 2)

    def held():
        try:
            tasks = start_tasks(tmp_path, storage)
        except ValueError:  # no tasks yet
            return None
        running = [t for t in tasks if t.state.name == "RUNNING" and SLOT_ATTR in t.system_attrs]
        return running[0] if running else None

    deadline = time.monotonic() + 300
    while (victim_start := held()) is None:
        assert time.monotonic() < deadline and all(p.poll() is None for p in procs)
        time.sleep(0.1)
    slot = victim_start.system_attrs[SLOT_ATTR]
    victim, survivor = procs[slot], procs[1 - slot]
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    out = finish(survivor)
    assert "wrote the record" in out
    tasks = {t.number: t for t in assert_starts_done_once(tmp_path, storage, 4)}
    killed = tasks[victim_start.number]
    assert killed.state.name == "FAIL"  # it died holding it
    (retry,) = [t for t in tasks.values() if t.system_attrs.get("failed_trial") == killed.number]
    assert retry.state.name == "COMPLETE" and retry.params == killed.params
    assert retry.system_attrs[SLOT_ATTR] == 1 - slot  # claimed again, by the survivor
    record = load_result(tmp_path / "results")
    ref = reference(tmp_path, storage, tmp_path, **FOUR_STARTS)
    assert_same_starts(record, ref)
    assert_same_best(record, ref)


CLAIMANT = """
import sys, time
from pathlib import Path
from swashlab.design.optimise.storage import Lease, StorageSpec, open_storage
from swashlab.design.optimise.tasks import Claim
spec = StorageSpec(sys.argv[1], Path(sys.argv[2]))
lease = Lease(spec, "claims", 3)
lease.claim()
claim = Claim(open_storage(spec), lease, "claims/record/k")
print(claim.take(), flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("backend", ["journal", "postgresql"])
def test_a_dead_claimants_record_claim_is_taken_over(tmp_path, backend, request):
    storage = request.getfixturevalue("pg_url") if backend == "postgresql" else ""
    spec = StorageSpec(storage, tmp_path / "optuna-journal.log")
    script = tmp_path / "claimant.py"
    script.write_text(textwrap.dedent(CLAIMANT))
    holder = subprocess.Popen(
        [sys.executable, str(script), storage, str(spec.journal)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "won"
        lease = Lease(spec, "claims", 0)
        lease.claim()
        mine = Claim(open_storage(spec), lease, "claims/record/k")
        assert mine.take() == "busy"  # a live holder
        assert mine.holder()["pid"] == holder.pid
    finally:
        holder.kill()
        holder.wait()
    assert mine.take() == "won"  # its lease died with it: taken over (the next generation)
    assert mine.study.study_name == "claims/record/k#1"
    mine.done(record="here")
    other = Lease(spec, "claims", 5)
    other.claim()
    late = Claim(open_storage(spec), other, "claims/record/k")
    assert late.take() == "done" and late.holder()["record"] == "here"
    lease.release()
    other.release()


def test_a_robust_study_with_two_workers_equals_one_process(tmp_path):
    study = shared_study(tmp_path, "", ROBUST, **ROBUST_BUDGET)
    finish(swashlab("study", "run", str(study), "--workers", "2", "--no-progress"))
    record = load_result(tmp_path / "results")
    assert len([n for n in shared_studies(tmp_path) if "/record/" in n]) == 1
    ref = reference(tmp_path, "", tmp_path, ROBUST, **ROBUST_BUDGET)
    assert record["robust"]["samples"] == ref["robust"]["samples"] == 5
    for part in ("robust_design", "nominal_optimum"):
        a, b = record["robust"][part], ref["robust"][part]
        for name, value in b["variables"].items():
            assert math.isclose(a["variables"][name], value, rel_tol=1e-7, abs_tol=1e-9)
        key = "worst_x_R.bandwidth_hz"
        assert math.isclose(a[key], b[key], rel_tol=1e-9)
        assert a["samples_violating_constraints"] == b["samples_violating_constraints"]
    assert record["best"]["feasible"] == ref["best"]["feasible"]
    for name, value in ref["best"]["variables"].items():
        assert math.isclose(record["best"]["variables"][name], value, rel_tol=1e-7, abs_tol=1e-9)


def test_acceptance_under_workers_lists_the_same_candidates_and_verdicts(tmp_path):
    study = shared_study(tmp_path, "", ACCEPTANCE, **NO_POLISH)
    finish(swashlab("study", "run", str(study), "--workers", "2", "--no-progress"))
    record = load_result(tmp_path / "results")
    ref = reference(tmp_path, "", tmp_path, ACCEPTANCE, **NO_POLISH)
    mine, theirs = record["acceptance"], ref["acceptance"]
    assert mine["evaluated"] and theirs["evaluated"] and mine["candidates"]
    assert mine["accepted"] == theirs["accepted"]
    assert len(mine["candidates"]) == len(theirs["candidates"])
    for a, b in zip(mine["candidates"], theirs["candidates"], strict=True):
        assert a["variables"] == b["variables"] and a["accepted"] == b["accepted"]
        assert a["rejected_because"] == b["rejected_because"]
        for x, y in zip(a["checks"], b["checks"], strict=True):
            assert x["passed"] == y["passed"]
            assert math.isclose(x["value"], y["value"], rel_tol=1e-9)
    assert record["best"]["variables"] == ref["best"]["variables"]
    assert record["best"]["feasible"] == ref["best"]["feasible"]
