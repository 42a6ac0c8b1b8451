"""The study-file schema: a full example round-trips; each mistake is one line naming the field."""

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.loop.controller import ControllerStructure
from swashlab.design.study.schema import (
    HARDWARE_LIMITS,
    METHODS,
    METRICS,
    Study,
    StudyError,
    load_study,
    resolve_limit,
)

FULL = """\
[study]
name = "max-bandwidth"
description = "Maximise the rotor-output -3 dB bandwidth"
seed = 42
results = "out/max-bandwidth"
storage = ""

[model]
kind = "2mass"  # rotor_mass is a 2-mass parameter (the 3-mass model refuses it)
parameters = { rotor_mass = 55.0 }

[structure]
sca = "PI"
feedback_actuator = "servo"

[controller]
servo_damping_ratio = 0.7

[[variables]]
name = "K_ls"
low = 0.05
high = 0.6

[[variables]]
name = "K_I"
low = 0.1
high = 100.0
log = true
start = 10.0

[[variables]]
name = "f2_f1"
low = 0.0
high = 3.0

[[objectives]]
metric = "bandwidth_hz"
output = "x_R"
direction = "maximize"

[[constraints]]
metric = "peak_db"
output = "x_R"
max = 1.0

[[constraints]]
metric = "phase_margin_deg"
min = 45.0

[[constraints]]
metric = "stable"

[[constraints]]
metric = "sine_spool_opening_m"
max = "valve_max_opening"

[optimizer]
method = "optuna+ipopt"
trials = 500
batch_size = 32
starts = 4
max_iter = 100
quick_trials = 50
quick_starts = 2

[compare]
thesis_strategies = true
"""

SECOND_OBJECTIVE = """\
[[objectives]]
metric = "peak_db"
output = "x_R"
direction = "minimize"

[[constraints]]
metric = "peak_db\""""


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def edited(*edits: tuple[str, str]) -> str:
    text = FULL
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def test_full_example_round_trips(tmp_path):
    path = write(tmp_path, FULL)
    study = load_study(path)
    again = Study.from_dict(study.to_dict())
    assert again == study
    assert again.to_dict() == study.to_dict()
    assert study.file_hash == hashlib.sha256(path.read_bytes()).hexdigest()
    assert again.file_hash is None and again.source == "<dict>"
    assert study.source == str(path)
    assert study.results_dir == (tmp_path / "out" / "max-bandwidth").resolve()
    assert study.storage_url is None
    assert study.journal_path == study.results_dir / "optuna-journal.log"


def test_helpers_give_canonical_names_and_model_objects(tmp_path):
    study = load_study(write(tmp_path, FULL))
    assert study.variable_names == ("layshaft_ratio", "sca_ki", "f2_f1")
    assert [v.name for v in study.variables] == ["K_ls", "K_I", "f2_f1"]  # spelling kept
    low, high = study.bounds
    np.testing.assert_array_equal(low, [0.05, 0.1, 0.0])
    np.testing.assert_array_equal(high, [0.6, 100.0, 3.0])
    np.testing.assert_allclose(study.initial, [0.325, 10.0, 1.5])
    params = study.plant_parameters({"K_ls": 0.3, "sca_ki": 5.0})
    assert params.rotor_mass == 55.0 and params.layshaft_ratio == 0.3
    controller = study.controller_parameters({"K_I": 5.0, "K_ls": 0.3})
    assert controller.servo_damping_ratio == 0.7 and controller.sca_ki == 5.0
    assert study.structure() == ControllerStructure(sca="PI", feedback_actuator="servo")
    assert study.constraints[3].max == "valve_max_opening"
    assert resolve_limit("valve_max_opening", params) == params.valve_max_opening
    assert resolve_limit("pump_share", params) == pytest.approx(59.2 / 3)
    assert Study.resolve_limit(2.5, params) == 2.5
    assert study.optimizer.trial_budget(quick=True) == 50
    assert study.optimizer.start_budget() == 4


def test_defaults_of_a_minimal_evaluate_only_study(tmp_path):
    text = '[study]\nname = "look"\nseed = 0\n[model]\nkind = "2mass"\n'
    text += '[optimizer]\nmethod = "none"\n'
    study = load_study(write(tmp_path, text))
    assert study.results_dir == (tmp_path / "results" / "look").resolve()
    assert study.structure() == ControllerStructure()
    assert study.variables == () and study.objectives == ()
    assert study.optimizer.trials == 2000 and study.compare.thesis_strategies is False
    assert Study.from_dict(study.to_dict()) == study


def test_multi_objective_is_fine_for_nsga2(tmp_path):
    text = edited(
        ('[[constraints]]\nmetric = "peak_db"', SECOND_OBJECTIVE),
        ('method = "optuna+ipopt"', 'method = "optuna-nsga2"'),
    )
    study = load_study(write(tmp_path, text))
    assert [o.label for o in study.objectives] == ["bandwidth_hz(x_R)", "peak_db(x_R)"]


BAD = {
    "missing field": ([("seed = 42\n", "")], "study.seed", "missing"),
    "missing table": ([("[study]", "[studies]")], "study", "missing"),
    "wrong type": ([("seed = 42", 'seed = "x"')], "study.seed", "must be an integer, got 'x'"),
    "bool for int": ([("seed = 42", "seed = true")], "study.seed", "must be an integer"),
    "negative seed": ([("seed = 42", "seed = -1")], "study.seed", "must be >= 0"),
    "unknown top-level key": ([("[study]", 'colour = "red"\n[study]')], "colour", "unknown key"),
    "unknown key in table": ([("seed = 42", 'seed = 42\nnme = "x"')], "study.nme", "unknown key"),
    "unknown key in array": ([("start = 10.0", "start = 10.0\nstep = 1")], "variables[1].step", ""),
    "bad name": ([('"max-bandwidth"', '"max bandwidth"')], "study.name", "letters, digits"),
    "bad storage": ([('storage = ""', 'storage = "mydb"')], "study.storage", "SQLAlchemy URL"),
    "lo > hi": (
        [("low = 0.05\nhigh = 0.6", "low = 0.6\nhigh = 0.2")],
        "variables[0].low",
        "must be below high (0.6 >= 0.2)",
    ),
    "lo == hi": (
        [("low = 0.05\nhigh = 0.6", "low = 0.2\nhigh = 0.2")],
        "variables[0].low",
        "must be below high (0.2 >= 0.2)",
    ),
    "unknown output": (
        [('output = "x_R"\ndirection', 'output = "x_S"\ndirection')],
        "objectives[0].output",
        "unknown 'x_S'",
    ),
    "unknown metric": (
        [('"bandwidth_hz"', '"bandwith_hz"')],
        "objectives[0].metric",
        "unknown 'bandwith_hz'",
    ),
    "unknown method": (
        [('"optuna+ipopt"', '"adam"')],
        "optimizer.method",
        "unknown 'adam'; expected one of none, ipopt, optuna-tpe, optuna-nsga2, optuna+ipopt",
    ),
    "nan": ([("max = 1.0", "max = nan")], "constraints[0].max", "finite"),
    "inf": ([("high = 0.6", "high = inf")], "variables[0].high", "must be a finite number"),
    "-inf": ([("min = 45.0", "min = -inf")], "constraints[1].min", "must be a finite number"),
    "nan parameter": ([("55.0", "nan")], "model.parameters.rotor_mass", "finite"),
    "unknown parameter": (
        [("rotor_mass = 55.0", "rotr_mass = 55.0")],
        "model.parameters.rotr_mass",
        "unknown plant parameter 'rotr_mass'; did you mean 'rotor_mass'?",
    ),
    "negative mass": (
        [("rotor_mass = 55.0", "rotor_mass = -1.0")],
        "model.parameters.rotor_mass",
        "must be > 0 kg",
    ),
    "unknown plant kind": ([('"2mass"', '"4mass"')], "model.kind", "unknown '4mass'"),
    "bad controller value": (
        [("servo_damping_ratio = 0.7", "servo_damping_ratio = -0.7")],
        "controller.servo_damping_ratio",
        "must be > 0",
    ),
    "unknown controller name": (
        [("servo_damping_ratio = 0.7", "K_P = 1.0")],
        "controller.K_P",
        "write sca_kp",
    ),
    "unknown variable": ([('"K_ls"', '"K_lx"')], "variables[0].name", "unknown design variable"),
    "variable needs structure block": (
        [('sca = "PI"', 'sca = "P"')],
        "variables[1].name",
        "K_I (sca_ki) needs structure.sca = PI or PID",
    ),
    "f2_f1 needs feedback actuator": (
        [('feedback_actuator = "servo"', 'feedback_actuator = "none"')],
        "variables[2].name",
        "needs structure.feedback_actuator",
    ),
    "log with low <= 0": (
        [("low = 0.1\nhigh = 100.0", "low = 0.0\nhigh = 100.0")],
        "variables[1].low",
        "must be > 0 when log = true",
    ),
    "start out of bounds": ([("start = 10.0", "start = 500.0")], "variables[1].start", "within"),
    "bound not a valid value": (
        [("low = 0.0\nhigh = 3.0", "low = -1.0\nhigh = 3.0")],
        "variables[2].low",
        "f2_f1 must be >= 0",
    ),
    "duplicate variable": (
        [('name = "f2_f1"', 'name = "layshaft_ratio"')],
        "variables[2].name",
        "already variables[0]",
    ),
    "variable also fixed": (
        [("servo_damping_ratio = 0.7", "sca_ki = 1.0")],
        "variables[1].name",
        "also set in [controller]",
    ),
    "two objectives with ipopt": (
        [('[[constraints]]\nmetric = "peak_db"', SECOND_OBJECTIVE), ('"optuna+ipopt"', '"ipopt"')],
        "objectives",
        "ipopt takes one objective, got 2",
    ),
    "no variables": (
        [(FULL[FULL.index("[[variables]]") : FULL.index("[[objectives]]")], "")],
        "variables",
        "missing",
    ),
    "constraint without min/max": ([("max = 1.0\n", "")], "constraints[0]", "needs min and/or max"),
    "channel constraint without output": (
        [('output = "x_R"\nmax = 1.0', "max = 1.0")],
        "constraints[0].output",
        "missing",
    ),
    "loop constraint with output": (
        [("min = 45.0", 'min = 45.0\noutput = "x_R"')],
        "constraints[1].output",
        "not used",
    ),
    "stable with a bound": (
        [('metric = "stable"', 'metric = "stable"\nmax = 1.0')],
        "constraints[2].max",
        "no bounds",
    ),
    "unknown hardware limit": (
        [('"valve_max_opening"', '"valve_max"')],
        "constraints[3].max",
        "unknown hardware limit 'valve_max'",
    ),
    "hardware limit in another unit": (
        [('"valve_max_opening"', '"pump_share"')],
        "constraints[3].max",
        "is in L/min",
    ),
    "zero trials": ([("trials = 500", "trials = 0")], "optimizer.trials", "must be >= 1"),
    "invalid TOML": ([("seed = 42", "seed = = 42")], "line 4", "invalid TOML"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_study_is_one_line_naming_file_and_field(tmp_path, case):
    edits, field, fragment = BAD[case]
    path = write(tmp_path, edited(*edits), "bad.toml")
    with pytest.raises(StudyError) as info:
        load_study(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {field}: "), message
    assert fragment in message, message
    assert info.value.field == field


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(StudyError, match=re.escape(f"{path}: no such study file")):
        load_study(path)


def test_from_dict_names_its_source():
    with pytest.raises(StudyError, match=r"^<dict>: study: missing"):
        Study.from_dict({"model": {"kind": "2mass"}})


def test_docs_describe_every_metric_method_and_limit():
    docs = (Path(__file__).parents[2] / "docs" / "study-format.md").read_text()
    for name in (*METRICS, *METHODS, *HARDWARE_LIMITS):
        assert f"`{name}`" in docs, name


def _robust_study(tmp_path, ranges: str, method: str = "optuna-tpe"):
    text = (Path(__file__).resolve().parents[2] / "studies" / "robust-bandwidth.toml").read_text()
    text = text.replace('method = "optuna+ipopt"', f'method = "{method}"')
    head, _, _ = text.partition("[robust.ranges]")
    path = tmp_path / "robust.toml"
    path.write_text(head + "[robust.ranges]\n" + ranges)
    return path


@pytest.mark.parametrize(
    "ranges, field",
    [
        ("blade_mas = 30.0\n", "robust.ranges.blade_mas"),
        ("blade_mass = [50.0, 20.0]\n", "robust.ranges.blade_mass"),
        ("blade_mass = 150.0\n", "robust.ranges.blade_mass"),
        ("blade_mass = [-10.0, 20.0]\n", "robust.ranges.blade_mass"),
        ("blade_mass = nan\n", "robust.ranges.blade_mass"),
    ],
)
def test_bad_robust_ranges_name_the_field(tmp_path, ranges, field):
    path = _robust_study(tmp_path, ranges)
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert field in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_robust_ranges_resolve_to_a_box(tmp_path):
    study = load_study(
        _robust_study(tmp_path, "blade_mass = 30.0\nblade_stiffness = [6e3, 1.2e4]\n")
    )
    box = study.robust.box(study.plant_parameters())
    nominal = study.plant_parameters().blade_mass
    assert box["blade_mass"] == pytest.approx((0.7 * nominal, 1.3 * nominal))
    assert box["blade_stiffness"] == (6e3, 1.2e4)
    with pytest.raises(StudyError, match="robust"):
        load_study(_robust_study(tmp_path, "blade_mass = 30.0\n", method="ipopt"))
