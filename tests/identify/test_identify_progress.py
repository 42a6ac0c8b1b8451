"""Progress of ``identify`` (issue 14): time-stamped stderr lines per candidate structure (i of
n) and per IPOPT start (i of n, status, iterations, cost), matching the record it writes;
silent in the Python API."""

import json
import re
from pathlib import Path

import pytest
from progress_lines import longest_gap, run_stamped
from progress_lines import texts as lines

SHIPPED = Path(__file__).resolve().parents[2] / "studies" / "identify-bench.toml"
CANDIDATE = re.compile(r"identify: candidate (\d+) of (\d+): (\S+) \((\d+) free parameters")
START = re.compile(
    r"identify (\S+): ipopt start (\d+) of (\d+): (\w+), (\d+) iterations, cost (\S+) \("
)
OUTCOME = re.compile(r"identify (\S+): (\w+), AIC ([-\d.]+), BIC ([-\d.]+)")


@pytest.fixture(scope="module")
def identify_run(tmp_path_factory):
    """(stderr lines with arrival times [s], record.json, wall time [s], load)."""
    out = tmp_path_factory.mktemp("identify-progress")
    arrived, _, ended, load = run_stamped(["identify", str(SHIPPED), "--out", str(out)])
    return arrived, json.loads((out / "record.json").read_text()), ended, load


def test_each_candidate_and_each_ipopt_start_is_shown(identify_run):
    record = identify_run[1]
    texts = lines(identify_run[0])
    candidates = record["candidates"]
    heard = [CANDIDATE.match(t) for t in texts if t.startswith("identify: candidate ")]
    assert [(int(m[1]), int(m[2]), m[3]) for m in heard] == [
        (i, len(candidates), c["structure"]) for i, c in enumerate(candidates, start=1)
    ]
    for m, c in zip(heard, candidates, strict=True):
        assert int(m[4]) == c["k"]
        starts = [
            START.match(t) for t in texts if t.startswith(f"identify {c['structure']}: ipopt")
        ]
        assert [int(s[2]) for s in starts] == list(range(1, c["starts"] + 1))
        assert all(int(s[3]) == c["starts"] for s in starts)
        assert [s[4] for s in starts] == c["start_statuses"]
        assert all(int(s[5]) > 0 for s in starts)
        # the best start's cost is IPOPT's objective at the fit: half its weighted RSS
        best = min(float(s[6]) for s in starts)
        assert best == pytest.approx(c["rss_weighted"] / 2, rel=1e-5)
        (outcome,) = [
            OUTCOME.match(t)
            for t in texts
            if t.startswith(f"identify {c['structure']}: ") and " AIC " in t
        ]
        assert outcome[2] == c["ipopt_status"]
        assert float(outcome[3]) == pytest.approx(c["aic"], abs=0.006)
        assert float(outcome[4]) == pytest.approx(c["bic"], abs=0.006)


def test_no_gap_between_identify_lines_is_longer_than_a_few_cpu_seconds(identify_run):
    arrived, _, ended, load = identify_run
    gap = longest_gap(arrived, ended, load)
    assert not gap, gap


def test_the_python_api_is_silent(capfd):
    from swashlab.design.identify.run import identify

    outcome = identify(SHIPPED)
    assert len(outcome.candidates) >= 2
    assert capfd.readouterr().err == ""
