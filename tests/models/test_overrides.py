"""Issue 14, finding 1: a parameter override is either read by the model kind or refused.

The read set is derived from the CasADi models; the references here are independent: the
numeric matrices of the linear models, perturbed one parameter at a time.
"""

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.loop.controller import ControllerStructure
from swashlab.design.loop.design import Design
from swashlab.models import BadInput, PlantParameters, linear_model, thesis
from swashlab.models.reads import LIMIT_PARAMETERS, check_overrides, parameters_read

ROOT = Path(__file__).resolve().parents[2]
SWASHLAB = Path(sys.executable).parent / "swashlab"


def _matrices(kind: str, params: PlantParameters) -> list[np.ndarray]:
    out = []
    for loop in ("open", "closed"):
        ss = linear_model(kind, loop).numeric(params)
        out += [ss.A, ss.B, ss.C, ss.D]
    return out


@pytest.mark.parametrize("kind", ["1mass", "2mass", "3mass"])
def test_every_refused_parameter_leaves_the_linear_model_unchanged(kind):
    base = thesis()
    reference = _matrices(kind, base)
    refused = set(PlantParameters.names()) - parameters_read(kind)
    assert refused, "every kind ignores some other kind's mass chain"
    for name in refused:
        changed = _matrices(kind, base.replace(**{name: getattr(base, name) * 1.3 + 1.0}))
        assert all(np.array_equal(a, b) for a, b in zip(reference, changed, strict=True)), name


@pytest.mark.parametrize(
    "kind, name",
    [("3mass", "blade_mass"), ("3mass", "swashplate_stiffness"), ("2mass", "rotor_mass")],
)
def test_a_read_mass_chain_parameter_changes_the_model(kind, name):
    base = thesis()
    changed = base.replace(**{name: getattr(base, name) * 1.3})
    assert name in parameters_read(kind)
    assert not np.allclose(_matrices(kind, base)[4], _matrices(kind, changed)[4])


def test_the_read_sets_follow_the_mass_chains():
    assert {"rotor_mass", "rotor_stiffness", "rotor_damping"}.isdisjoint(parameters_read("3mass"))
    assert {"blade_mass", "swashplate_mass"}.isdisjoint(parameters_read("2mass"))
    for kind in ("1mass", "2mass", "3mass"):
        assert LIMIT_PARAMETERS <= parameters_read(kind)


def test_refusal_names_the_parameter_its_counterpart_and_what_the_kind_reads():
    with pytest.raises(BadInput) as info:
        check_overrides("3mass", {"rotor_mass": 60.0})
    text = str(info.value)
    assert text.startswith("parameter rotor_mass: not read by the 3mass model")
    assert "swashplate_mass + blade_mass" in text and "blade_stiffness" in text
    assert "\n" not in text and len(text) <= 400
    with pytest.raises(BadInput, match=r"did you mean blade_mass\?"):
        check_overrides("3mass", ["blade_mas"])
    check_overrides("3mass", ["blade_mass", "layshaft_ratio", "valve_max_opening"])


def test_python_api_refuses_a_design_whose_override_its_kind_ignores():
    with pytest.raises(BadInput, match="rotor_stiffness: not read by the 3mass model"):
        Design("3mass", thesis(rotor_stiffness=1.5e4), ControllerStructure(sca="PI"))
    Design("3mass", thesis(blade_stiffness=1.5e4), ControllerStructure(sca="PI"))
    Design("2mass", thesis(rotor_stiffness=1.5e4))


def test_readme_example_overrides_a_parameter_the_3mass_model_reads():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    line = next(x for x in readme.splitlines() if x.startswith("params = thesis("))
    namespace: dict = {"thesis": thesis}
    exec(line, namespace)
    assert namespace["params"] != thesis()
    Design("3mass", namespace["params"])  # refused before the README was fixed


@pytest.mark.parametrize(
    "args, needle",
    [
        (("model", "show", "3mass", "--param", "rotor_mass=60"), "swashplate_mass + blade_mass"),
        (
            ("model", "ss", "2mass", "--param", "blade_mass=60"),
            "its 2mass counterpart is rotor_mass",
        ),
        (("model", "show", "2mass", "--param", "rotr_mass=60"), "did you mean rotor_mass?"),
        (("evaluate", "3mass", "--param", "rotor_damping=100"), "counterpart is blade_damping"),
    ],
)
def test_cli_refuses_an_ignored_override_in_one_line(args, needle):
    proc = subprocess.run([str(SWASHLAB), *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and needle in proc.stderr


def _study(edit) -> dict:
    data = tomllib.loads((ROOT / "studies" / "robust-bandwidth.toml").read_text("utf-8"))
    edit(data)
    return data


@pytest.mark.parametrize(
    "edit, field",
    [
        (
            lambda d: d["model"].setdefault("parameters", {}).update(rotor_mass=60.0),
            "model.parameters.rotor_mass",
        ),
        (
            lambda d: d["robust"]["ranges"].update(rotor_stiffness=30.0),
            "robust.ranges.rotor_stiffness",
        ),
    ],
)
def test_study_file_refuses_a_parameter_its_kind_ignores(edit, field):
    from swashlab.design.study.schema import Study

    with pytest.raises(BadInput) as info:
        Study.from_dict(_study(edit), "s.toml")
    assert f"s.toml: {field}: not read by the 3mass model" in str(info.value)


def test_sweep_file_refuses_a_range_its_kind_ignores(tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        '[sweep]\nname = "x"\nseed = 1\nsamples = 8\nsampler = "sobol"\n'
        f'results = "{tmp_path / "out"}"\n'
        '[design]\nkind = "3mass"\n[design.values]\nK_ls = 0.3\n'
        "[ranges]\nrotor_mass = { pct = 30 }\n",
        encoding="utf-8",
    )
    proc = subprocess.run(
        [str(SWASHLAB), "sweep", str(sweep)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 2 and not (tmp_path / "out").exists()
    assert "sweep.toml: ranges.rotor_mass: not read by the 3mass model" in proc.stderr


def test_schedule_file_refuses_a_variable_its_kind_ignores(tmp_path):
    from swashlab.design.gaintable.table import load_schedule

    text = (ROOT / "studies" / "gain-schedule.toml").read_text(encoding="utf-8")
    path = tmp_path / "schedule.toml"
    path.write_text(
        text.replace('variable = "bulk_modulus"', 'variable = "rotor_damping"').replace(
            "values = [1.0e9, 1.2e9, 1.4e9, 1.6e9]", "values = [100.0, 200.0]"
        ),
        encoding="utf-8",
    )
    with pytest.raises(BadInput, match=r"schedule\.variable: rotor_damping: not read by the 3mass"):
        load_schedule(path)
