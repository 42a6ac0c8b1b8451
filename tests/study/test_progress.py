"""Progress on long work (issue 14, finding 2): what ``study run`` shows on stderr while it works.

The renderer is checked line by line against a fake clock; then a small robust study is run
through the command line as a user would, its stderr read as it arrives: the search shows its
best-so-far and feasible count (equal to the record's), IPOPT shows start i of n with each
start's status (the record's), the exchange shows each round's worst case (the record's), and no
gap between two lines is longer than a few seconds of a CPU's time.
"""

import io
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.optimise.robust import sample_set
from swashlab.design.progress import (
    SILENT,
    Callback,
    Lines,
    as_progress,
    events_only,
    iteration_listener,
)
from swashlab.design.study.run import StudyContext
from swashlab.design.study.schema import load_study

SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent)) or shutil.which(
    "swashlab"
)


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_lines_stamp_every_phase_and_note_and_throttle_steps_with_an_eta():
    clock, out = Clock(), io.StringIO()
    progress = Lines(out, interval=1.0, clock=clock)
    progress.phase("optuna-tpe", 100, "trials")
    clock.now = 0.5
    progress.step(10, best=4.0671, feasible=3)  # within the interval: not shown
    clock.now = 2.0
    progress.step(20, best=4.0671, feasible=5)  # 20 of 100 in 2 s: 8 s left
    progress.note("ipopt start 1 of 2: Solve_Succeeded")
    clock.now = 2.1
    progress.step(100, best=float("nan"), feasible=7)  # the last step is always shown
    assert out.getvalue().splitlines() == [
        "[    0.0 s] optuna-tpe: 100 trials",
        "[    2.0 s] optuna-tpe 20/100 trials, best 4.067, feasible 5, ETA 8 s",
        "[    2.0 s] ipopt start 1 of 2: Solve_Succeeded",
        "[    2.1 s] optuna-tpe 100/100 trials, best –, feasible 7",
    ]


def test_the_older_callback_hears_every_step_and_silent_hears_nothing():
    heard = []
    progress = as_progress(lambda done, total, state: heard.append((done, total, state)))
    assert isinstance(progress, Callback) and events_only(progress) is SILENT
    progress.phase("optuna-tpe", 64, "trials")
    progress.note("not a step")
    progress.step(32, "study")
    assert heard == [(32, 64, "study")]
    assert as_progress(None) is SILENT and events_only(SILENT) is SILENT
    lines = Lines(io.StringIO())
    assert as_progress(lines) is lines and events_only(lines) is lines


def test_an_ipopt_iteration_listener_shows_the_start_the_iteration_and_the_objective_in_hz():
    clock, out = Clock(), io.StringIO()
    progress = Lines(out, interval=0.0, clock=clock)
    progress.phase("ipopt", 4, "starts")
    listener = iteration_listener(progress, 1, "bandwidth", scale=10.0, start="2 of 4")
    clock.now = 1.0
    listener(12, 0.40671)  # the NLP's objective t in units of 10 Hz: 4.0671 Hz
    worst = iteration_listener(progress, 0, "worst", round="1 of at most 8")
    clock.now = 2.0
    worst(3, 2.5)  # already in Hz
    assert out.getvalue().splitlines()[1:] == [
        "[    1.0 s] ipopt 1/4 starts, start 2 of 4, iteration 12, bandwidth 4.067 Hz, ETA 3 s",
        "[    2.0 s] ipopt 0/4 starts, round 1 of at most 8, iteration 3, worst 2.5 Hz",
    ]


STUDY = """
[study]
name = "robust-progress"
seed = 3

[model]
kind = "2mass"

[structure]
sca = "P"
rotor_velocity_feedback = true

[[variables]]
name = "K_ls"
low = 0.02
high = 0.5
log = true

[[variables]]
name = "K_P"
low = 0.0
high = 3.0

[[variables]]
name = "K_vR"
low = -0.2
high = 0.2

[[objectives]]
metric = "bandwidth_hz"
output = "x_R"
direction = "maximize"

[[constraints]]
metric = "peak_db"
output = "x_R"
max = 2.0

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
trials = 64
quick_trials = 64
batch_size = 32
starts = 2
quick_starts = 2
max_iter = 40

[robust]
vertices = true
samples = 0

[robust.ranges]
rotor_mass = 10.0
rotor_stiffness = 10.0
"""

STAMP = re.compile(r"^\[\s*([\d.]+) s\] (.*)$")


@pytest.fixture(scope="module")
def robust_run(tmp_path_factory):
    """(stderr lines with their arrival times [s], the record, the run's wall time [s], load,
    stdout, the study file)."""
    assert SWASHLAB, "the swashlab console script is not installed"
    folder = tmp_path_factory.mktemp("progress")
    (folder / "robust-progress.toml").write_text(STUDY)
    arrived: list[tuple[float, str]] = []
    started = time.monotonic()
    proc = subprocess.Popen(
        [SWASHLAB, "study", "run", "robust-progress.toml", "--quick"],
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    stdout: list[str] = []
    reader = threading.Thread(target=lambda: stdout.append(proc.stdout.read()))
    reader.start()
    for line in proc.stderr:
        arrived.append((time.monotonic() - started, line.rstrip("\n")))
    proc.wait(timeout=900)
    reader.join()
    ended = time.monotonic() - started
    assert proc.returncode == 0, "\n".join(line for _, line in arrived)
    load = os.getloadavg()[0]
    record = json.loads((folder / "results" / "robust-progress" / "result.json").read_text())
    return arrived, record, ended, load, stdout[0], folder / "robust-progress.toml"


def _texts(run) -> list[str]:
    texts = []
    for _, line in run[0]:
        match = STAMP.match(line)
        assert match, f"an unstamped progress line: {line!r}"
        texts.append(match[2])
    return texts


def test_the_search_shows_best_so_far_and_the_feasible_count(robust_run):
    _, record, *_ = robust_run
    steps = [t for t in _texts(robust_run) if t.startswith("optuna-tpe ")]
    pattern = re.compile(r"optuna-tpe (\d+)/64 trials, best x_R.bandwidth_hz (\S+), feasible (\d+)")
    parsed = [pattern.match(t) for t in steps]
    assert parsed and all(parsed), steps
    assert parsed[-1][1] == "64"  # the last batch is always shown
    optuna = record["optimizer_status"]["optuna"]
    assert int(parsed[-1][3]) == optuna["trials_feasible"]
    feasible = [int(p[3]) for p in parsed]
    assert feasible == sorted(feasible)
    best = optuna["history"][-1][1]  # the record's best feasible value after the last trial
    if best is None:
        assert parsed[-1][2] == "–"
    else:
        assert float(parsed[-1][2]) == pytest.approx(best, rel=5e-4)


def test_ipopt_shows_start_i_of_n_with_each_starts_outcome(robust_run):
    _, record, *_ = robust_run
    starts = record["optimizer_status"]["ipopt_nominal"]["starts"]
    texts = _texts(robust_run)
    n = len(starts)
    for i, start in enumerate(starts, start=1):
        (line,) = [t for t in texts if t.startswith(f"ipopt start {i} of {n}: ")]
        if start["status"] == "unstable start":
            assert "unstable" in line
            continue
        assert f": {start['status']}, {start['iterations']} iterations" in line
        assert f"bandwidth {start['bandwidth_hz']:.4g} Hz" in line
    iterations = [t for t in texts if re.match(rf"ipopt \d/{n} starts, start \d of {n}, ", t)]
    assert all("iteration " in t and " Hz" in t for t in iterations)
    # iteration lines come at most once a second: a start that takes longer must show some
    if any(start.get("seconds", 0.0) > 2.0 for start in starts):
        assert iterations, texts


def test_the_exchange_shows_each_round_and_its_worst_sample(robust_run):
    _, record, *_ = robust_run
    rounds = record["optimizer_status"]["ipopt_exchange"]["rounds"]
    texts = _texts(robust_run)
    for r, entry in enumerate(rounds, start=1):
        assert f"exchange round {r} of at most 8: IPOPT on {len(entry['active'])} of 5 samples" in (
            texts
        )
        (done,) = [t for t in texts if t.startswith(f"exchange round {r}: ")]
        assert f"{entry['status']}, {entry['iterations']} iterations" in done
        assert f"worst {entry['checked_worst_bandwidth_hz']:.4g} Hz at sample " in done
        assert ("violated: none" in done) == (entry["violated_samples"] == 0)
    # iteration lines come at most once a second: a round that takes longer must show some,
    # and so must the exchange as a whole
    shown = {
        r
        for r in range(1, len(rounds) + 1)
        if any(t.startswith(f"robust exchange, round {r} of at most 8, iteration ") for t in texts)
    }
    assert all(r in shown for r, e in enumerate(rounds, start=1) if e["seconds"] > 2.0), texts
    if sum(e["seconds"] for e in rounds) > 2.0:
        assert shown, texts


def test_no_gap_between_progress_lines_is_longer_than_a_few_cpu_seconds(robust_run):
    arrived, _, ended, load, *_ = robust_run
    times = [0.0, *(t for t, _ in arrived), ended]
    gaps = [(b - a, i) for i, (a, b) in enumerate(itertools.pairwise(times))]
    worst, at = max(gaps)
    # a few seconds of one core's time: on a machine loaded beyond its cores, a process gets a
    # share of a core, so the wall-clock bound scales with load / cores
    bound = 5.0 * max(1.0, load / (os.cpu_count() or 1))
    before = arrived[at - 1][1] if at > 0 else "(start)"
    assert worst <= bound, (
        f"{worst:.1f} s without output after {before!r} (bound {bound:.1f} s at load {load:.1f})"
    )


def test_the_robust_record_names_the_violated_constraint_of_every_sample(robust_run):
    # issue 14, finding 4: "samples violating 3" says which constraint, sample by sample; checked
    # against the exact one-at-a-time evaluation of each design on each plant sample
    _, record, _, _, stdout, file = robust_run
    study = load_study(file)
    ctx = StudyContext(study)
    names, samples = sample_set(
        ctx.params,
        study.robust.box(ctx.params),
        vertices=study.robust.vertices,
        samples=study.robust.samples,
        seed=study.study.seed,
    )
    for label in ("robust_design", "nominal_optimum"):
        entry = record["robust"][label]
        nominal = ctx.design(list(entry["variables"].values()))
        expected = []
        for i, values in enumerate(samples):
            plant = nominal.params.replace(**dict(zip(names, values, strict=True)))
            design = Design(nominal.kind, plant, nominal.structure, nominal.controller)
            ev = evaluate(design, usage_frequency_hz=entry["worst_x_R.bandwidth_hz"])
            _, rows = ctx.check(ev)
            failed = [r["constraint"] for r in rows if not r["satisfied"]]
            if not ev.stable:  # an unstable plant fails "stable"; its other figures do not exist
                failed = ["stable"]
            if failed:
                expected.append({"sample": i, "constraints": failed})
        assert entry["violating_samples"] == expected, label
        assert entry["samples_violating_constraints"] == len(expected)
        counts = {}
        for s in expected:
            for c in s["constraints"]:
                counts[c] = counts.get(c, 0) + 1
        assert entry["violations_by_constraint"] == counts
        if expected:  # study run prints them by name
            assert f"{label.replace('_', ' ')} violates: " in stdout
            for c, n in counts.items():
                assert f"{c} on {n} sample" in stdout
    # the objective row says which figure is which: nominal, 1 cm, worst case (chosen on it)
    assert "bandwidth_hz(x_R), nominal plant (small signal)" in stdout
    assert "bandwidth_hz(x_R), nominal plant, 1 cm sine within the usage limits" in stdout
    assert "bandwidth_hz(x_R), worst case over 5 samples (chosen on this)" in stdout
