"""Progress of ``verify`` (issue 14): one time-stamped stderr line per sine of the sweeps (its
amplitude, frequency, simulation time and result) and per check (its time and verdict), each
matching the JSON it prints; nothing on stderr with ``--no-progress`` or from the Python API."""

import json
import re

import pytest
from progress_lines import longest_gap, run_stamped, texts

DESIGN = ["verify", "--kind", "2mass", "--design", "K_ls=0.3,K_P=1", "--json"]
SINE = re.compile(r"sine ±(\S+) mm at (\S+) Hz \((\S+) s\): x_R (\S+) dB, (\S+)°$")
CHECK = re.compile(r"check (\w+) \((\S+) s\): (PASS|FAIL|FAILED RUN), (.*)$")


@pytest.fixture(scope="module")
def verify_run():
    """(stderr lines with arrival times [s], the printed JSON, wall time [s], load)."""
    arrived, stdout, ended, load = run_stamped(DESIGN)
    return arrived, json.loads(stdout), ended, load


def test_one_line_per_sine_with_its_result(verify_run):
    record = verify_run[1]
    sines = [SINE.match(t) for t in texts(verify_run[0]) if t.startswith("sine ")]
    assert sines and all(sines)
    expected = []
    for r in record["responses"]:
        for f, g in zip(r["frequencies_hz"], r["gains_db"], strict=True):
            expected.append((round(r["amplitude_m"] * 1e3, 6), f, g))
    heard = [(float(s[1]), float(s[2]), float(s[4])) for s in sines]
    assert len(heard) == len(expected)
    for (mm, f, g), (amp, freq, gain) in zip(sorted(heard), sorted(expected), strict=True):
        assert mm == pytest.approx(amp) and f == pytest.approx(freq, rel=5e-4)
        assert g == pytest.approx(gain, abs=0.006)


def test_one_line_per_check_with_its_verdict(verify_run):
    record = verify_run[1]
    checks = [CHECK.match(t) for t in texts(verify_run[0]) if t.startswith("check ")]
    assert checks and all(checks)
    assert [c[1] for c in checks] == [c["name"] for c in record["checks"]]
    for line, check in zip(checks, record["checks"], strict=True):
        mark = "PASS" if check["passed"] else ("FAIL" if check["ok"] else "FAILED RUN")
        assert line[3] == mark and line[4] == check["verdict"]


def test_no_gap_between_verify_lines_is_longer_than_a_few_cpu_seconds(verify_run):
    arrived, _, ended, load = verify_run
    gap = longest_gap(arrived, ended, load)
    assert not gap, gap


def test_no_progress_and_the_python_api_are_silent(capfd):
    from swashlab.design.cli import main
    from swashlab.design.cli.common import parse_design
    from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
    from swashlab.design.loop.design import Design
    from swashlab.design.verify import verify_design
    from swashlab.models import thesis

    plant, control = parse_design("K_ls=0.3,K_P=1")
    design = Design(
        "2mass",
        thesis(**plant),
        ControllerStructure(sca="P"),
        ControllerParameters.default(**control),
    )
    verify_design(design, quick=True)
    assert capfd.readouterr().err == ""
    assert main([*DESIGN, "--no-progress", "--amplitude", "0.005"]) == 0
    assert capfd.readouterr().err == ""
