"""Running studies: shipped files at reduced budgets, resume, determinism, bad input."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.study.run import load_result, run_study
from swashlab.design.study.schema import Study, StudyError, load_study
from swashlab.models.errors import PlanChanged

STUDIES = Path(__file__).resolve().parents[2] / "studies"
SWASHLAB = Path(sys.executable).parent / "swashlab"


def _in(tmp_path: Path, name: str, **changes) -> Study:
    """A shipped study with its results in tmp_path (and optional table changes)."""
    data = load_study(STUDIES / name).to_dict()
    data["study"]["results"] = str(tmp_path / data["study"]["name"])
    for table, values in changes.items():
        data[table] = {**data.get(table, {}), **values}
    return Study.from_dict(data, source=name)


@pytest.fixture(scope="module")
def extended(tmp_path_factory):
    study = _in(tmp_path_factory.mktemp("ext"), "max-bandwidth-extended.toml")
    return study, run_study(study, quick=True)


def test_thesis_strategies_study_records_every_strategy(tmp_path):
    record = run_study(_in(tmp_path, "thesis-strategies.toml"))
    rows = record["thesis_strategies"]
    assert len(rows) == 12
    assert (
        record["provenance"]["study_file_sha256"] is None
        or len(record["provenance"]["study_file_sha256"]) == 64
    )
    assert (tmp_path / "thesis-strategies" / "result.json").exists()
    unstable = {(r["sca"], r["f2_f1"]) for r in rows if not r["stable"]}
    assert unstable == {("none", 1.0), ("none", 3.0)}


def test_extended_optimum_dominates_the_thesis_strategies(extended):
    _, record = extended
    best = record["best"]
    assert best["feasible"], best["constraints"]
    within = [r for r in record["thesis_strategies"] if r["within_physical_limits"]]
    assert within and all(r["dominated_by_best"] for r in within), within
    x_r = best["evaluation"]["channels"]["x_R"]
    assert x_r["peak_db"] <= 1.0 + 1e-9
    assert x_r["bandwidth_hz"] > max(r["bandwidth_hz"] for r in within)


def test_ipopt_agrees_with_the_global_phase(extended):
    # The IPOPT polish starts from the global phase's best points (Optuna's trials; at the quick
    # budget the batched screen): its optimum must be within 2 % of the global phase's best
    # feasible design, or better.
    _, record = extended
    status = record["optimizer_status"]
    if "optuna" in status:
        history = [v for _, v in status["optuna"]["history"] if v is not None]
        best = max(history) if history else None
    else:
        best = status["global_phase"]["best_feasible"]
    ipopt = [s["bandwidth_hz"] for s in status["ipopt"]["starts"] if s["success"]]
    assert ipopt, status["ipopt"]
    if best is not None:
        assert max(ipopt) >= 0.98 * best


def test_quick_nominal_run_screens_then_polishes_and_is_no_worse(extended):
    # At the quick budget the nominal optuna+ipopt study runs no trials (they found nothing
    # feasible at this budget, measured); IPOPT from the 4096-point screen reaches at least the
    # optimum the trials-then-polish path reached before (4.0666 Hz, feasible).
    study, record = extended
    status = record["optimizer_status"]
    assert "optuna" not in status
    phase = status["global_phase"]
    assert phase["method"] == "sobol screen" and phase["samples"] == 4096
    assert "quick budget" in phase["reason"]
    assert phase["seconds"] > 0 and 0 <= phase["feasible"] <= phase["samples"]
    assert len(status["ipopt"]["starts"]) == study.optimizer.start_budget(quick=True)
    best = record["best"]
    assert best["feasible"], best["constraints"]
    assert best["objectives"]["bandwidth_hz(x_R)"] >= 4.0666


def test_the_reports_budget_names_the_screen_that_ran_not_the_files_trials(extended):
    # The file asks for quick_trials = 384; the quick nominal run spent none of them (above).
    from swashlab.design.report.document import Doc
    from swashlab.design.report.sections import provenance_section

    study, record = extended
    doc = Doc()
    provenance_section(doc, [record])
    budget = next(line for line in doc.markdown().splitlines() if line.startswith("| budget |"))
    starts = study.optimizer.start_budget(quick=True)
    assert budget == (
        f"| budget | quick (--quick): Sobol screen of 4096 designs, no search trials, "
        f"{starts} starts |"
    )
    assert study.optimizer.trial_budget(quick=True) == 384


def test_same_file_and_seed_give_the_same_result(tmp_path):
    small = {"quick_trials": 128, "quick_starts": 2}  # determinism needs no more starts
    first = run_study(_in(tmp_path / "a", "max-bandwidth.toml", optimizer=small), quick=True)
    second = run_study(_in(tmp_path / "b", "max-bandwidth.toml", optimizer=small), quick=True)
    assert first["best"]["variables"] == second["best"]["variables"]
    assert first["best"]["objectives"] == second["best"]["objectives"]


def test_running_again_resumes_and_keeps_completed_trials(tmp_path):
    small = {"method": "optuna-tpe", "quick_trials": 64, "batch_size": 32}
    study = _in(tmp_path, "max-bandwidth.toml", optimizer=small)
    run_study(study, quick=True)
    journal = study.journal_path.read_bytes()
    bigger = _in(tmp_path, "max-bandwidth.toml", optimizer={**small, "quick_trials": 128})
    record = run_study(bigger, quick=True)
    assert record["optimizer_status"]["optuna"]["trials_complete"] == 128
    assert study.journal_path.read_bytes().startswith(journal)  # appended, nothing rewritten


def test_resuming_a_changed_problem_is_refused_and_writes_nothing(tmp_path, capsys):
    # Trials of another problem (here: a tighter peak limit) must not be mixed into this one;
    # a bigger budget alone (above) resumes.
    small = {"method": "optuna-tpe", "quick_trials": 32, "batch_size": 32}
    study = _in(tmp_path, "max-bandwidth.toml", optimizer=small)
    run_study(study, quick=True)
    before = {p: p.read_bytes() for p in study.results_dir.iterdir()}
    data = study.to_dict()
    data["constraints"][0]["max"] = 0.5
    changed = Study.from_dict(data, source="changed.toml")
    with pytest.raises(StudyError) as err:
        run_study(changed, quick=True)
    assert isinstance(err.value, PlanChanged)
    message = str(err.value)
    assert message.startswith("changed.toml: study.name: ") and "constraints changed" in message
    assert "\n" not in message
    assert {p: p.read_bytes() for p in study.results_dir.iterdir()} == before


def test_kill_minus_nine_loses_no_completed_trial(tmp_path):
    study_file = tmp_path / "long.toml"
    data = load_study(STUDIES / "max-bandwidth.toml").to_dict()
    data["study"]["results"] = str(tmp_path / "results")
    data["optimizer"].update({"method": "optuna-tpe", "trials": 100000, "batch_size": 16})
    study_file.write_text(_toml(data))
    proc = subprocess.Popen(
        [str(SWASHLAB), "study", "run", str(study_file), "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    journal = tmp_path / "results" / "optuna-journal.log"
    deadline = time.time() + 120
    while time.time() < deadline and (not journal.exists() or journal.stat().st_size < 60_000):
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(journal)))
    before = optuna.load_study(study_name=data["study"]["name"], storage=storage)
    complete = [t.number for t in before.trials if t.state.name == "COMPLETE"]
    assert len(complete) >= 16
    data["optimizer"]["trials"] = len(complete) + 16
    study_file.write_text(_toml(data))
    subprocess.run(
        [str(SWASHLAB), "study", "run", str(study_file), "--no-progress"],
        check=True,
        capture_output=True,
        timeout=300,
    )
    after = optuna.load_study(
        study_name=data["study"]["name"], storage=JournalStorage(JournalFileBackend(str(journal)))
    )
    states = {t.number: t.state.name for t in after.trials}
    assert all(states[n] == "COMPLETE" for n in complete)
    assert "RUNNING" not in states.values()
    assert sum(s == "COMPLETE" for s in states.values()) == len(complete) + 16


def _toml(data: dict) -> str:
    """Minimal TOML writer for the study dicts used here."""
    lines = []

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return repr(v)

    for table, content in data.items():
        if isinstance(content, list):
            for item in content:
                lines.append(f"[[{table}]]")
                lines += [f"{k} = {value(v)}" for k, v in item.items() if v is not None]
        elif isinstance(content, dict):
            lines.append(f"[{table}]")
            lines += [f"{k} = {value(v)}" for k, v in content.items() if v is not None]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: s.replace("seed = 20261213", 'seed = "x"'), "study.seed"),
        (lambda s: s.replace("low = 0.01", "low = 0.9"), "variables[0].low"),
        (lambda s: s.replace('output = "x_R"', 'output = "x_Q"', 1), "objectives[0].output"),
        (lambda s: s.replace("max = 1.0", "max = nan"), "constraints[0].max"),
        (lambda s: s + "\n[extra]\nkey = 1\n", "extra"),
        (lambda s: s.replace("[study]\n", '[study]\ncolour = "red"\n'), "study.colour"),
        (lambda s: s.replace('name = "max-bandwidth"\n', ""), "study.name"),
    ],
)
def test_bad_study_file_is_one_line_nonzero_exit_and_writes_nothing(tmp_path, edit, field):
    text = (STUDIES / "max-bandwidth.toml").read_text()
    text = text.replace('name = "max-bandwidth"\n', 'name = "max-bandwidth"\nresults = "out"\n')
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(text))
    proc = subprocess.run(
        [str(SWASHLAB), "study", "run", str(bad), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and field in lines[0], proc.stderr
    assert proc.stdout == ""
    assert not (tmp_path / "out").exists()


def test_show_reads_the_record(extended):
    study, _ = extended
    record = load_result(study.results_dir)
    proc = subprocess.run(
        [str(SWASHLAB), "study", "show", str(study.results_dir), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(proc.stdout)["best"]["variables"] == record["best"]["variables"]
    np.testing.assert_allclose(
        list(record["best"]["variables"].values()),
        list(json.loads(proc.stdout)["best"]["variables"].values()),
    )
