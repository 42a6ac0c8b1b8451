"""Several workers on one study storage (journal file and a real PostgreSQL server): the budget
shared and completed exactly once, dead workers' trials failed and retried, kills survived.

Small 2-mass studies with tiny budgets; the workers are real processes (``swashlab study run
--workers N`` and ``swashlab study worker``), killed with SIGKILL where a test says so.
"""

import collections
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

from swashlab.design.optimise.storage import SLOT_ATTR, StorageSpec, open_storage
from swashlab.design.study.run import load_result

SWASHLAB = Path(sys.executable).parent / "swashlab"
NAME = "workers"
STUDY = """
[study]
name = "{name}"
seed = 7
results = "{results}"
storage = "{storage}"

[model]
kind = "2mass"

[structure]
sca = "P"

[[variables]]
name = "K_ls"
low = 0.02
high = 0.5
log = true

[[variables]]
name = "K_P"
low = 0.0
high = 3.0

[[objectives]]
metric = "bandwidth_hz"
output = "x_R"
direction = "maximize"

[[constraints]]
metric = "peak_db"
output = "x_R"
max = 10.0

[[constraints]]
metric = "stable"

[[constraints]]
metric = "phase_margin_deg"
min = 45.0

[[constraints]]
metric = "sine_flow_l_per_min"
max = "pump_share"

[optimizer]
method = "optuna+ipopt"
trials = {trials}
batch_size = {batch}
starts = 2
max_iter = 100
"""


def write_study(
    folder: Path, storage: str = "", trials: int = 96, batch: int = 16, **extra
) -> Path:
    """The small 2-mass study in ``folder`` (results beside it) on ``storage``."""
    folder.mkdir(parents=True, exist_ok=True)
    text = STUDY.format(
        name=NAME, results=folder / "results", storage=storage, trials=trials, batch=batch
    )
    for old, new in extra.items():
        text = text.replace(old, new)
    path = folder / "study.toml"
    path.write_text(text)
    return path


def trials_of(folder: Path, storage: str = "") -> list[optuna.trial.FrozenTrial]:
    """The study's trials ([] before a worker created it); reading writes nothing."""
    spec = StorageSpec(storage, folder / "results" / "optuna-journal.log")
    if not storage and not spec.journal.exists():
        return []
    try:
        study = optuna.load_study(study_name=NAME, storage=open_storage(spec))
    except KeyError:
        return []
    return study.get_trials(deepcopy=True)


def swashlab(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [str(SWASHLAB), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kwargs
    )


def finish(proc: subprocess.Popen, timeout: float = 900) -> str:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err.decode()[-2000:]
    return out.decode()


@pytest.fixture(scope="module")
def one_worker(uninterrupted_study):
    """The study run by one process (tests/study/conftest.py): the reference record, trials."""
    return load_result(uninterrupted_study / "results"), trials_of(uninterrupted_study)


def searched(trials) -> list:
    """The trials of the search budget (not the IPOPT optimum the study adds as a trial)."""
    return [t for t in trials if t.user_attrs.get("source") != "ipopt"]


def assert_budget_done_once(trials, budget: int) -> None:
    states = collections.Counter(t.state.name for t in searched(trials))
    assert states["COMPLETE"] == budget, states
    assert states["RUNNING"] == 0 and states["WAITING"] == 0, states


def assert_same_best(record: dict, reference: dict) -> None:
    """The same design within the optimiser's tolerance (IPOPT: 1e-8; exact bandwidth 1e-6)."""
    assert record["best"]["feasible"] and reference["best"]["feasible"]
    for name, value in reference["best"]["variables"].items():
        assert math.isclose(record["best"]["variables"][name], value, rel_tol=1e-4, abs_tol=1e-6)
    for label, value in reference["best"]["objectives"].items():
        assert math.isclose(record["best"]["objectives"][label], value, rel_tol=1e-6)


def run_workers(folder: Path, storage: str, count: int, budget: int) -> list[str]:
    """``count`` workers started together (``study worker``), then ``study run`` on the
    finished search: the record."""
    study = write_study(folder, storage, trials=budget)
    procs = [swashlab("study", "worker", str(study), "--slot", str(k)) for k in range(count)]
    outs = [finish(p) for p in procs]
    finish(swashlab("study", "run", str(study), "--no-progress"))
    return outs


@pytest.mark.parametrize("count", [2])
def test_workers_on_a_journal_share_the_budget_exactly_once(tmp_path, count, one_worker):
    reference, _ = one_worker
    outs = run_workers(tmp_path, "", count, budget=96)
    trials = trials_of(tmp_path)
    assert_budget_done_once(trials, 96)
    slots = collections.Counter(t.system_attrs[SLOT_ATTR] for t in searched(trials))
    assert len(slots) >= 2, (slots, outs)  # the work was shared
    complete = [t for t in searched(trials) if t.state.name == "COMPLETE"]
    assert len({tuple(t.params.values()) for t in complete}) == 96  # no duplicate draws
    assert_same_best(load_result(tmp_path / "results"), reference)


@pytest.mark.parametrize("count", [3])
def test_workers_on_postgresql_share_the_budget_exactly_once(tmp_path, count, pg_url, one_worker):
    reference, _ = one_worker
    run_workers(tmp_path, pg_url, count, budget=96)
    trials = trials_of(tmp_path, pg_url)
    assert_budget_done_once(trials, 96)
    assert len({t.system_attrs[SLOT_ATTR] for t in searched(trials)}) >= 2
    complete = [t for t in searched(trials) if t.state.name == "COMPLETE"]
    assert len({tuple(t.params.values()) for t in complete}) == 96  # no duplicate draws
    assert_same_best(load_result(tmp_path / "results"), reference)


def _wait_for(condition, timeout: float = 180, every: float = 0.3):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        time.sleep(every)
    raise AssertionError("timed out")


@pytest.mark.parametrize("backend", ["journal", "postgresql"])
def test_kill_minus_nine_of_one_worker_fails_and_retries_its_trials(tmp_path, backend, request):
    storage = request.getfixturevalue("pg_url") if backend == "postgresql" else ""
    study = write_study(tmp_path, storage, trials=160, batch=16)
    survivor = swashlab("study", "worker", str(study), "--slot", "0")
    victim = swashlab("study", "worker", str(study), "--slot", "1")

    def victim_busy():
        trials = trials_of(tmp_path, storage)
        mine = [t for t in trials if t.system_attrs.get(SLOT_ATTR) == 1]
        done = [t for t in mine if t.state.name == "COMPLETE"]
        # a RUNNING trial with all its parameters: the kill lands in a batch being evaluated,
        # not while the next one is asked (a half-asked trial is drawn anew, not retried)
        drawn = any(t.state.name == "RUNNING" and len(t.params) == 2 for t in mine)
        return trials if len(done) >= 16 and drawn else None

    before = _wait_for(victim_busy, every=0.05)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    finish(survivor)
    after = {t.number: t for t in trials_of(tmp_path, storage)}
    assert_budget_done_once(after.values(), 160)
    complete_before = [t.number for t in before if t.state.name == "COMPLETE"]
    assert all(after[n].state.name == "COMPLETE" for n in complete_before)  # none lost
    killed = [
        n for n, t in after.items() if t.system_attrs.get(SLOT_ATTR) == 1 and t.state.name == "FAIL"
    ]
    killed = [n for n in killed if not after[n].user_attrs.get("surplus")]
    # a trial killed while asked (a parameter missing) was never evaluated: drawn anew, no retry
    killed = [n for n in killed if len(after[n].params) == 2]
    assert killed  # the victim died with RUNNING trials: failed now
    retried = {t.system_attrs.get("failed_trial"): t for t in after.values()}
    for n in killed:  # each retried with its parameters, and the retry completed
        assert retried[n].state.name == "COMPLETE" and retried[n].params == after[n].params


def test_a_worker_on_a_changed_problem_is_refused_in_one_line(tmp_path):
    study = write_study(tmp_path, trials=16)
    finish(swashlab("study", "worker", str(study), "--slot", "0"))
    changed = write_study(tmp_path / "changed", trials=16, **{"max = 10.0": "max = 9.0"})
    changed.write_text(changed.read_text().replace(str(tmp_path / "changed"), str(tmp_path)))
    journal = tmp_path / "results" / "optuna-journal.log"
    size = journal.stat().st_size
    proc = swashlab("study", "worker", str(changed))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and out == b""
    lines = err.decode().splitlines()
    assert len(lines) == 1 and "study.name: " in lines[0] and "constraints changed" in lines[0]
    assert journal.stat().st_size == size  # nothing written


def test_repeated_kills_and_resumes_end_in_the_uninterrupted_run(tmp_path, one_worker):
    """Six runs killed at random points (kill -9), each followed by a resume (the 20-kill run is
    benchmarks/bench_workers.py --kills 20): the completed count never decreases, no restart
    stalls, nothing stays RUNNING, and the search is the uninterrupted one, trial for trial
    (tests/study/test_kills.py: 20 kills at seeded storage writes, journal and PostgreSQL)."""
    reference, reference_trials = one_worker
    study = write_study(tmp_path)
    rng = random.Random(12)
    counts, killed = [0], 0
    journal = tmp_path / "results" / "optuna-journal.log"
    for _ in range(6):
        size = journal.stat().st_size if journal.exists() else 0
        proc = swashlab("study", "run", str(study), "--no-progress")
        # a random point once this run has written a few trials (about 2.3 kB each)
        _wait_for(
            lambda size=size, proc=proc: (
                proc.poll() is not None
                or (journal.exists() and journal.stat().st_size > size + 5000)
            ),
            every=0.02,
        )
        time.sleep(rng.uniform(0.0, 0.25))  # short: on a tmpfs a run writes ~40 trials/s
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed += 1
        proc.wait()
        counts.append(sum(t.state.name == "COMPLETE" for t in searched(trials_of(tmp_path))))
        assert counts[-1] >= counts[-2]
    assert killed >= 3 and 0 < counts[1] < 96  # killed mid-search (a late run may finish first)
    finish(swashlab("study", "run", str(study), "--no-progress"))
    trials = trials_of(tmp_path)
    assert_budget_done_once(trials, 96)

    def drawn(ts):  # the completed search trials in trial-number order
        done = sorted(
            (t for t in searched(ts) if t.state.name == "COMPLETE"), key=lambda t: t.number
        )
        return [(t.params, t.values) for t in done]

    assert drawn(trials) == drawn(reference_trials)  # trial for trial, float for float
    assert_same_best(load_result(tmp_path / "results"), reference)
