"""``--params FILE`` on ``bench replay`` and ``verify``: the identified set changes what they
compute, and a bad file is one line naming it (exit 2, nothing printed)."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.cli import main
from swashlab.models import linear_model
from swashlab.models.parameter_files import read_parameter_file

SHIPPED = Path(__file__).resolve().parents[2] / "studies" / "data" / "identified-bench.toml"


def _linear_lag_deg(params, frequency_hz: float) -> float:
    g = linear_model("1mass").numeric(params).frequency_response(np.array([frequency_hz]))[0, 0]
    return float(-np.degrees(np.angle(g[0] / -(params.lever_b / params.lever_a))))


def test_bench_replay_takes_the_identified_set(capsys):
    assert main(["bench", "replay", "LOW_F", "--json"]) == 0
    (default,) = json.loads(capsys.readouterr().out)["sines"]
    assert main(["bench", "replay", "LOW_F", "--params", str(SHIPPED), "--json"]) == 0
    (identified,) = json.loads(capsys.readouterr().out)["sines"]
    sheet = read_parameter_file(SHIPPED).parameters
    # K_v 76 instead of 39.8 1/s: about half the lag at 0.217 Hz; the nonlinear rig at ±1 cm
    # against the linear model on the same set
    expected = _linear_lag_deg(sheet, 0.217)
    assert identified["model_phase_lag_deg"] == pytest.approx(expected, abs=0.3)
    assert default["model_phase_lag_deg"] - identified["model_phase_lag_deg"] > 0.6


def test_verify_design_takes_the_identified_set():
    from swashlab.design.cli.verify import _design

    args = argparse.Namespace(
        source=None,
        design="K_ls=0.3,K_P=1.0,K_I=5.0,f2_f1=0.5",
        kind="3mass",
        params=str(SHIPPED),
        param=["bulk_modulus=1.2e9"],
        sca=None,
        feedback_actuator=None,
        servo_damping=None,
    )
    design, _ = _design(args)
    sheet = read_parameter_file(SHIPPED).parameters
    assert design.params.lever_b == pytest.approx(sheet.lever_b)  # from the file
    assert design.params.layshaft_ratio == 0.3  # --design wins
    assert design.params.bulk_modulus == 1.2e9  # --param wins over the file


@pytest.mark.parametrize(
    "command", [["bench", "replay", "LOW_F"], ["verify", "--design", "K_ls=0.3"]]
)
def test_a_bad_parameter_file_is_one_line_naming_it(tmp_path, capsys, command):
    bad = tmp_path / "p.toml"
    bad.write_text("[parameters.lever_b]\nvalue = -1\n")
    assert main([*command, "--params", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [
        f"swashlab: error: {bad}: parameters.lever_b: must be > 0 -, got -1.0"
    ]


def _schedule_with(tmp_path, parameters: str) -> Path:
    studies = SHIPPED.parents[1]
    text = (studies / "gain-schedule.toml").read_text()
    text = text.replace('[model]\nkind = "3mass"\n', f'[model]\nkind = "3mass"\n{parameters}\n')
    assert parameters in text
    path = tmp_path / "schedule.toml"
    path.write_text(text)
    return path


def test_a_schedule_file_takes_a_parameter_file(tmp_path):
    from swashlab.design.gaintable.table import load_schedule

    scheduled = load_schedule(_schedule_with(tmp_path, f'parameters = "{SHIPPED}"'))
    sheet = read_parameter_file(SHIPPED)
    # K_ls is a design variable and bulk_modulus the scheduling variable: neither from the file
    assert scheduled.study.model.parameters == {"lever_b": sheet.entries["lever_b"].value}
    assert scheduled.study.plant_parameters().lever_b == sheet.entries["lever_b"].value


def test_a_bad_parameter_file_in_a_schedule_is_one_line(tmp_path, capsys):
    bad = tmp_path / "p.toml"
    bad.write_text("[parameters.lever_b]\nvalue = -1\n")
    path = _schedule_with(tmp_path, f'parameters = "{bad}"')
    assert main(["table", "run", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [
        f"swashlab: error: {bad}: parameters.lever_b: must be > 0 -, got -1.0"
    ]
    assert not (tmp_path / "results").exists()
