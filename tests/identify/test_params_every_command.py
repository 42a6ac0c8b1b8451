"""``--params FILE`` on ``sweep`` and ``table run`` (and ``[model] parameters`` in sweep files),
with ``evaluate`` and ``strategies`` beside them: the identified set changes the printed numbers
by what an independent :func:`evaluate` on that set gives, and a bad file is one line naming
the file and the field, exit 2, nothing written."""

import json
import shutil
from pathlib import Path

import pytest

from swashlab.design.analysis.evaluation import evaluate
from swashlab.design.cli import main
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.design import Design
from swashlab.models import thesis
from swashlab.models.parameter_files import read_parameter_file

STUDIES = Path(__file__).resolve().parents[2] / "studies"
SHIPPED = STUDIES / "data" / "identified-bench.toml"
GAINS = {"sca_kp": 1.0, "sca_ki": 2.0, "f2_f1": 0.5}
STRUCTURE = ControllerStructure(sca="PI", feedback_actuator="servo")

SWEEP = """[sweep]
name = "{name}"
samples = 8
results = "out/{name}"
{model}
[design]
kind = "3mass"
values = {{ K_P = 1.0, K_I = 2.0, f2_f1 = 0.5 }}
structure = {{ sca = "PI", feedback_actuator = "servo" }}

[ranges]
blade_mass = {{ pct = 30 }}
"""


def _independent(params) -> dict[str, float]:
    """x_R bandwidth [Hz], peak [dB] and phase margin [°] of the test design on ``params``."""
    design = Design("3mass", params, STRUCTURE, ControllerParameters.default(**GAINS))
    e = evaluate(design)
    xr = e.channels["x_R"]
    return {
        "x_R.bandwidth_hz": xr.bandwidth_hz,
        "x_R.peak_db": xr.peak_db,
        "phase_margin_deg": e.margins.phase_margin_deg,
    }


def _sweep(tmp_path: Path, capsys, name: str, model: str = "", *flags: str) -> dict:
    path = tmp_path / f"{name}.toml"
    path.write_text(SWEEP.format(name=name, model=model))
    assert main(["sweep", str(path), "--json", "--no-progress", *flags]) == 0
    return json.loads(capsys.readouterr().out)


def test_sweep_takes_the_identified_set_from_the_file_and_from_params(tmp_path, capsys):
    shutil.copy(SHIPPED, tmp_path / "identified.toml")
    default = _sweep(tmp_path, capsys, "plain")["nominal"]
    in_file = _sweep(tmp_path, capsys, "infile", '[model]\nparameters = "identified.toml"\n')
    on_line = _sweep(tmp_path, capsys, "online", "", "--params", str(SHIPPED))
    sheet = read_parameter_file(SHIPPED).parameters
    expected, base = _independent(sheet), _independent(thesis())
    assert in_file["design"]["layshaft_ratio"] == pytest.approx(sheet.layshaft_ratio)
    for summary in (in_file, on_line):
        for key, value in expected.items():
            # the change the file makes is the change evaluate() on the file's set makes
            assert summary["nominal"][key] - default[key] == pytest.approx(
                value - base[key], rel=1e-6, abs=1e-9
            )
    assert abs(expected["x_R.bandwidth_hz"] - base["x_R.bandwidth_hz"]) > 0.05  # it matters


def test_sweep_design_values_win_over_the_file(tmp_path, capsys):
    model = f'[model]\nparameters = "{SHIPPED}"\n'
    summary = _sweep(tmp_path, capsys, "kls", model, "--set", "K_ls=0.2")
    assert summary["design"]["layshaft_ratio"] == 0.2
    sheet = read_parameter_file(SHIPPED).parameters
    assert summary["design"]["parameters_from_file"]["lever_b"] == sheet.lever_b


def _small_schedule(folder: Path) -> Path:
    lines = []
    for line in (STUDIES / "gain-schedule.toml").read_text().splitlines():
        if line.startswith("values = "):
            line = "values = [1.2e9, 1.6e9]"
        elif line.startswith("starts = "):
            line = "starts = 1"
        lines.append(line)
        if line.startswith("seed = "):
            lines.append('results = "out"')
    path = folder / "schedule.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_table_run_takes_the_identified_set(tmp_path, capsys):
    path = _small_schedule(tmp_path)
    assert main(["table", "run", str(path), "--quick", "--json", "--params", str(SHIPPED)]) == 0
    record = json.loads(capsys.readouterr().out)
    sheet = read_parameter_file(SHIPPED).parameters
    assert record["parameters"]["lever_b"] == pytest.approx(sheet.lever_b)  # from the file
    for row in record["rows"]:
        # the printed row is the design on the identified set: evaluate() agrees
        plant = {"bulk_modulus": row["bulk_modulus"]}
        control = {}
        for spec in record["variables"]:
            target = plant if spec["target"] == "plant" else control
            target[spec["parameter"]] = row[spec["column"]]
        design = Design(
            "3mass",
            sheet.replace(**plant),
            ControllerStructure(**record["structure"]),
            ControllerParameters(**record["controller"]).replace(**control),
        )
        e = evaluate(design)
        assert row["x_R_bandwidth_hz"] == pytest.approx(e.channels["x_R"].bandwidth_hz, rel=1e-6)
        assert row["x_R_peak_db"] == pytest.approx(e.channels["x_R"].peak_db, abs=1e-6)


def test_evaluate_and_strategies_take_the_identified_set(capsys):
    design = "K_P=1,K_I=2,f2_f1=0.5"
    assert main(["evaluate", "3mass", "--design", design, "--sca", "PI", "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    flags = ["--params", str(SHIPPED)]
    assert main(["evaluate", "3mass", "--design", design, "--sca", "PI", "--json", *flags]) == 0
    identified = json.loads(capsys.readouterr().out)
    sheet = read_parameter_file(SHIPPED).parameters
    expected, base = _independent(sheet), _independent(thesis())
    for summary, values in ((default, base), (identified, expected)):
        xr = summary["channels"]["x_R"]
        assert xr["bandwidth_hz"] == pytest.approx(values["x_R.bandwidth_hz"], rel=1e-9)
        assert xr["peak_db"] == pytest.approx(values["x_R.peak_db"], abs=1e-9)
    assert main(["strategies", "3mass", "--json", *flags]) == 0
    rows = json.loads(capsys.readouterr().out)["strategies"]
    from swashlab.design.loop.strategies import strategies

    controller = ControllerParameters.default(servo_damping_ratio=7.0)
    own = strategies("3mass", sheet, controller, feedback_actuator="servo")
    assert [r["strategy"] for r in rows] == [s.name for s in own]
    for row, s in zip(rows, own, strict=True):
        e = evaluate(s.design)
        assert row["stable"] == e.stable
        if e.stable:
            got = row["channels"]["x_R"]["bandwidth_hz"]
            assert got == pytest.approx(e.channels["x_R"].bandwidth_hz, rel=1e-9)


BAD = {
    "missing": (None, "no such parameter file"),
    "unknown": ("[parameters.blade_mas]\nvalue = 1.0\n", "parameters.blade_mas: unknown"),
    "negative mass": (
        "[parameters.blade_mass]\nvalue = -1.0\n",
        "parameters.blade_mass: must be > 0 kg, got -1.0",
    ),
    "nan": ("[parameters.blade_mass]\nvalue = nan\n", "parameters.blade_mass.value: must be"),
}

COMMANDS = {
    "sweep": lambda tmp: ["sweep", str(_sweep_file(tmp))],
    "table run": lambda tmp: ["table", "run", str(_small_schedule(tmp))],
    "evaluate": lambda tmp: ["evaluate", "3mass", "--design", "K_P=1"],
    "strategies": lambda tmp: ["strategies", "3mass"],
    "certify": lambda tmp: ["certify", "3mass", "--range", "blade_mass=±10%"],
}


def _sweep_file(folder: Path) -> Path:
    path = folder / "sweep.toml"
    path.write_text(SWEEP.format(name="bad", model=""))
    return path


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_parameter_file_is_one_line_exit_2_nothing_written(tmp_path, capsys, command, bad):
    text, problem = BAD[bad]
    params = tmp_path / "params.toml"
    if text is not None:
        params.write_text(text)
    argv = COMMANDS[command](tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main([*argv, "--params", str(params)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert line.startswith(f"swashlab: error: {params}: ")
    assert problem in line
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def _result_with_variables(folder: Path) -> Path:
    """A result folder: the verify tests' best design, its study varying K_ls and K_P."""
    best = json.loads((Path(__file__).parents[1] / "verify" / "best_design.json").read_text())
    study = {"variables": [{"name": "K_ls", "low": 0.01, "high": 0.6}, {"name": "K_P"}]}
    record = {"best": {"design": best["design"]}, "study": study}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "result.json").write_text(json.dumps(record))
    return folder


def test_a_study_design_keeps_its_design_variables_under_params(tmp_path):
    # verify RESULT --params and certify --study RESULT --params: the file's plant values
    # replace the design's, except the study's design variables (K_ls here), as in sweeps
    import argparse

    from swashlab.design.cli import certify, verify
    from swashlab.design.verify.sources import best_design, result_of

    folder = _result_with_variables(tmp_path)
    record, label = result_of(folder)
    own = best_design(record, label)
    sheet = read_parameter_file(SHIPPED).parameters
    assert sheet.layshaft_ratio != own.params.layshaft_ratio
    args = argparse.Namespace(source=str(folder), design="", params=str(SHIPPED), param=[])
    design, _ = verify._design(args)
    args = argparse.Namespace(
        study=str(folder),
        kind=own.kind,
        design="",
        params=str(SHIPPED),
        param=[],
        sca=None,
        feedback_actuator=None,
        servo_damping=None,
    )
    certified = certify._design(args)
    for d in (design, certified):
        assert d.params.layshaft_ratio == own.params.layshaft_ratio  # the study's own
        assert d.params.lever_b == pytest.approx(sheet.lever_b)  # from the file
        assert d.controller == own.controller


def test_a_sweep_of_a_study_design_keeps_its_design_variables_under_params(tmp_path, capsys):
    study = tmp_path / "study.toml"
    shutil.copy(STUDIES / "max-bandwidth-extended.toml", study)
    _result_with_variables(tmp_path / "results" / "max-bandwidth-extended")
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        '[sweep]\nname = "of-study"\nsamples = 8\n[design]\nstudy = "study.toml"\n'
        "[ranges]\nblade_mass = { pct = 10 }\n"
    )
    args = ["sweep", str(sweep), "--json", "--no-progress", "--params", str(SHIPPED)]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    best = json.loads((tmp_path / "results" / "max-bandwidth-extended" / "result.json").read_text())
    own = best["best"]["design"]["parameters"]
    sheet = read_parameter_file(SHIPPED).parameters
    assert summary["design"]["layshaft_ratio"] == own["layshaft_ratio"]  # a design variable
    assert summary["design"]["parameters_from_file"] == {"lever_b": sheet.lever_b}
    design = Design(
        "3mass",
        thesis(**{**own, "lever_b": sheet.lever_b}),
        ControllerStructure(**best["best"]["design"]["structure"]),
        ControllerParameters(**best["best"]["design"]["controller"]),
    )
    e = evaluate(design)
    nominal = summary["nominal"]
    assert nominal["x_R.bandwidth_hz"] == pytest.approx(e.channels["x_R"].bandwidth_hz, rel=1e-6)
    assert nominal["x_R.dc_gain"] == pytest.approx(e.channels["x_R"].dc_gain, rel=1e-9)
