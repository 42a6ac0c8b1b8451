"""The main job's work on two cores gives what one core gives, bit for bit: IPOPT's starts in
forked children, and the Sobol screen's two halves joined."""

import os
from pathlib import Path

import numpy as np
import pytest

from swashlab.design import forking
from swashlab.design.optimise import ipopt, screening
from swashlab.design.study.run import StudyContext, study_problem
from swashlab.design.study.schema import load_study

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    not (hasattr(os, "fork") and len(os.sched_getaffinity(0)) >= 2), reason="one core, no fork"
)


@pytest.fixture
def forks(monkeypatch):
    """Count the forks, with forking forced (whatever the load)."""
    monkeypatch.setenv(forking.FORK_ENV, "1")
    # a thread an earlier test in this pytest worker left running would keep can_fork serial;
    # these tests are about the fork (the thread rule: tests/test_forking.py)
    monkeypatch.setattr(forking.threading, "active_count", lambda: 1)
    count = []
    fork = forking.Pending._fork

    def counted(self):
        count.append(1)
        fork(self)

    monkeypatch.setattr(forking.Pending, "_fork", counted)
    return count


@pytest.fixture(scope="module")
def problem():
    study = load_study(ROOT / "studies" / "max-bandwidth-extended.toml")
    return study_problem(StudyContext(study), smooth=True)


def _serial(monkeypatch, fn, *args, **kwargs):
    monkeypatch.setenv(forking.FORK_ENV, "0")
    try:
        return fn(*args, **kwargs)
    finally:
        monkeypatch.setenv(forking.FORK_ENV, "1")


def test_ipopt_starts_in_a_forked_child_end_where_they_end_in_one_process(
    problem, forks, monkeypatch
):
    smooth = problem.smooth
    lo, hi = np.asarray(smooth.low), np.asarray(smooth.high)
    starts = [lo + f * (hi - lo) for f in (0.3, 0.5, 0.7)]
    kw = {"starts": starts, "n_random": 0, "max_iter": 6}  # short solves: the same path
    serial = _serial(monkeypatch, ipopt.solve_bandwidth, smooth, **kw)
    assert not forks
    forked = ipopt.solve_bandwidth(smooth, **kw)
    assert forks == [1, 1]  # starts 2 and 3 each in a child
    assert len(forked.starts) == len(serial.starts) == 3
    for a, b in zip(forked.starts, serial.starts, strict=True):
        assert (a.start, a.design, a.status, a.iterations) == (
            b.start,
            b.design,
            b.status,
            b.iterations,
        )
        assert a.bandwidth_hz == b.bandwidth_hz or (
            np.isnan(a.bandwidth_hz) and np.isnan(b.bandwidth_hz)
        )
        assert (a.evaluation is None) == (b.evaluation is None)
        if a.evaluation is not None:
            assert a.evaluation.to_dict() == b.evaluation.to_dict()
    assert any(s.iterations > 0 for s in forked.starts)
    for given, a in zip(starts, forked.starts, strict=True):  # each start where it was given
        np.testing.assert_allclose(a.start, given, rtol=1e-12)


def test_the_screen_in_two_halves_equals_one_batch(problem, forks, monkeypatch):
    serial = _serial(monkeypatch, screening.sobol_screen, problem, 7, samples=256)
    forked = screening.sobol_screen(problem, 7, samples=256)
    assert forks == [1]
    for name in ("values", "violation", "objective", "feasible"):
        assert getattr(forked, name).tobytes() == getattr(serial, name).tobytes(), name
    # and one batch of all rows, straight from the evaluator, gives the same metrics
    whole = problem.evaluator.evaluate(serial.values)
    halves = screening._evaluate_halves(problem, serial.values)
    assert list(whole) == list(halves)
    for key in whole:
        assert np.array_equal(whole[key], halves[key], equal_nan=True), key
