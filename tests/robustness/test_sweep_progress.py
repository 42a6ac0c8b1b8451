"""Progress of a sweep (issue 14): time-stamped lines on stderr from the command line (chunks
done of the total, samples/s, the stable share and the running worst cases, an ETA), checked
against the summary it writes; silent in the Python API."""

import json
import re

import pytest
from progress_lines import longest_gap, run_stamped
from progress_lines import texts as lines

from swashlab.design.robustness.sweep import load_sweep, run_sweep

SWEEP = """[sweep]
name = "progress"
seed = 2
samples = 2000

[design]
kind = "2mass"
values = { K_ls = 0.3, K_P = 1.0 }
structure = { sca = "P" }

[ranges]
rotor_mass = { pct = 20 }
rotor_stiffness = { pct = 20 }
"""
STEP = re.compile(
    r"sweep progress (\d+)/8 chunks, samples (\d+), samples/s \S+, stable ([\d.]+)%, "
    r"worst bandwidth (\S+) Hz, worst peak (\S+) dB, worst PM (\S+)°(, ETA .*)?$"
)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """(stderr lines with arrival times [s], summary.json, wall time [s], load, stdout)."""
    folder = tmp_path_factory.mktemp("sweep-progress")
    (folder / "progress.toml").write_text(SWEEP)
    args = ["sweep", "progress.toml", "--chunk", "256", "--threads", "1"]
    arrived, stdout, ended, load = run_stamped(args, cwd=folder)
    summary = json.loads((folder / "results" / "progress" / "summary.json").read_text())
    return arrived, summary, ended, load, stdout


def test_the_cli_shows_chunks_rate_and_the_running_worst_case(cli_run):
    arrived, summary, *_ = cli_run
    texts = lines(arrived)
    assert "sweep progress: 8 chunks" in texts  # 2000 samples + nominal in chunks of 256
    steps = [STEP.match(t) for t in texts if t.startswith("sweep progress ") and "/8" in t]
    assert steps and all(steps), texts
    last = steps[-1]
    assert last[1] == "8" and last[2] == "2001" and last[7] is None  # no ETA when done
    # the last line's figures are the summary's
    assert float(last[3]) == pytest.approx(100 * summary["stable_fraction"], abs=0.006)
    worst = summary["worst_case"]
    assert float(last[4]) == pytest.approx(worst["min_bandwidth_hz"]["value"], rel=5e-4)
    assert float(last[5]) == pytest.approx(worst["max_peak_db"]["value"], rel=5e-4, abs=5e-4)
    assert float(last[6]) == pytest.approx(worst["min_phase_margin_deg"]["value"], rel=5e-4)
    done = [int(s[1]) for s in steps]
    assert done == sorted(done)
    assert any(t.startswith("sweep progress: writing samples.parquet") for t in texts)


def test_no_gap_between_sweep_lines_is_longer_than_a_few_cpu_seconds(cli_run):
    arrived, _, ended, load, _ = cli_run
    gap = longest_gap(arrived, ended, load)
    assert not gap, gap


def test_stdout_is_the_summary_alone(cli_run):
    stdout = cli_run[4]
    assert stdout.startswith("sweep progress (2mass, sca=P,fb=none): sobol, 2000 samples")
    assert "chunks" not in stdout


def test_the_python_api_is_silent(tmp_path, capfd):
    (tmp_path / "s.toml").write_text(SWEEP.replace("samples = 2000", "samples = 64"))
    summary = run_sweep(load_sweep(tmp_path / "s.toml"))
    assert summary["sweep"]["rows"] == 65
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""
