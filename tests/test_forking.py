"""The second core's helper: a forked child's results equal the serial ones, in order, and its
errors, death and cancellation reach the parent; it stays serial where forking is unsafe."""

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swashlab.design import forking
from swashlab.design.forking import FORK_ENV, can_fork, fork_map, start

needs_fork = pytest.mark.skipif(
    not (hasattr(os, "fork") and len(os.sched_getaffinity(0)) >= 2), reason="one core, no fork"
)


@pytest.fixture
def alone(monkeypatch):
    """This pytest worker as if no other thread ran: a thread an earlier test in the same worker
    left running would keep ``can_fork`` serial, and these tests are about the fork. The thread
    rule itself: ``test_serial_when_disabled_or_threads_run``."""
    monkeypatch.setattr(forking.threading, "active_count", lambda: 1)


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


@needs_fork
def test_fork_map_keeps_order_with_each_next_item_in_a_child(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    assert can_fork()
    out = fork_map(_square_and_pid, range(5))
    assert [v for v, _ in out] == [x * x for x in range(5)]
    pids = [pid for _, pid in out]
    assert pids[0] == os.getpid() and len(set(pids)) == 5
    # more items than processes: process k takes items k, k + 3, ...
    out = fork_map(_square_and_pid, range(7), processes=3)
    assert [v for v, _ in out] == [x * x for x in range(7)]
    pids = [pid for _, pid in out]
    assert {pids[i] for i in (0, 3, 6)} == {os.getpid()}
    assert len({pids[1], pids[4]}) == 1 and len({pids[2], pids[5]}) == 1
    assert len(set(pids)) == 3


@needs_fork
def test_numpy_results_come_back_bit_identical(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    rng = np.random.default_rng(3)
    mats = [rng.standard_normal((12, 12)) for _ in range(6)]
    forked = fork_map(np.linalg.eigvals, mats)
    serial = [np.linalg.eigvals(m) for m in mats]
    for a, b in zip(forked, serial, strict=True):
        assert a.tobytes() == b.tobytes()


def _fails(x: int) -> int:
    if x == 1:
        raise ValueError(f"bad item {x}")
    return x


@needs_fork
def test_an_error_in_the_child_is_raised_in_the_parent(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    with pytest.raises(ValueError, match="bad item 1"):
        fork_map(_fails, [0, 1, 2])


def _dies() -> None:
    os._exit(3)


@needs_fork
def test_a_child_that_dies_is_an_error_not_a_hang(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    pending = start(_dies)
    assert pending.forked
    with pytest.raises(RuntimeError, match="forked worker died"):
        pending.result()


@needs_fork
def test_cancel_stops_the_child(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    pending = start(time.sleep, 60)
    pid = pending._pid
    started = time.perf_counter()
    pending.cancel()
    assert time.perf_counter() - started < 5
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no zombie left


def test_serial_when_disabled_or_threads_run(monkeypatch):
    monkeypatch.setenv(FORK_ENV, "0")
    assert not can_fork()
    assert {pid for _, pid in fork_map(_square_and_pid, range(4))} == {os.getpid()}
    pending = start(_square_and_pid, 5)
    assert not pending.forked and pending.result() == (25, os.getpid())
    monkeypatch.setenv(FORK_ENV, "1")
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not can_fork()  # a fork would copy the other thread's held locks
    finally:
        stop.set()
        thread.join()


def _nested(x: int) -> list:
    return fork_map(_square_and_pid, [x, x + 1])


@needs_fork
def test_a_child_does_not_fork_again(monkeypatch, alone):
    monkeypatch.setenv(FORK_ENV, "1")
    (_, in_child) = fork_map(_nested, [0, 10])
    assert [v for v, _ in in_child] == [100, 121]
    assert len({pid for _, pid in in_child}) == 1 and not forking.in_child()


@needs_fork
def test_a_child_dies_with_its_parent(tmp_path):
    """A ``kill -9`` of the parent (a run, a report) leaves no child computing behind."""
    import subprocess
    import sys

    script = (
        "import os, signal, sys, time\n"
        "from swashlab.design.forking import start\n"
        "p = start(time.sleep, 600)\n"
        "print(p._pid, flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    env = {**os.environ, FORK_ENV: "1"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    child = int(out.stdout.split()[0])
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{child}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            break
        if state in ("Z", "X"):
            break
        time.sleep(0.05)
    else:
        os.kill(child, 9)
        pytest.fail("the child outlived its parent")


@needs_fork
def test_by_default_it_forks_only_when_a_core_is_free(monkeypatch, alone):
    """Unset, ``SWASHLAB_FORK`` forks while the 1-minute load average is below the cores: on a
    machine already busy the forks would only add their own cost."""
    monkeypatch.delenv(FORK_ENV, raising=False)
    cores = len(os.sched_getaffinity(0))
    monkeypatch.setattr(forking.os, "getloadavg", lambda: (cores - 0.5, 0.0, 0.0))
    assert can_fork()
    monkeypatch.setattr(forking.os, "getloadavg", lambda: (float(cores), 0.0, 0.0))
    assert not can_fork()
    assert {pid for _, pid in fork_map(_square_and_pid, range(3))} == {os.getpid()}
    monkeypatch.setenv(FORK_ENV, "1")  # forced: whatever the load
    assert can_fork()
