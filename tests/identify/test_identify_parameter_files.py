"""Parameter-set files (models.parameter_files): round trip, and one-line errors."""

from pathlib import Path

import pytest

from swashlab.models.errors import FileError
from swashlab.models.parameter_files import (
    ParameterEntry,
    file_overrides,
    read_parameter_file,
    render_parameter_file,
    write_parameter_file,
)
from swashlab.models.parameters import thesis


def test_a_written_datasheet_reads_back_exactly(tmp_path):
    params = thesis(layshaft_ratio=0.2780731, lever_b=1.48111)
    entries = {"layshaft_ratio": ParameterEntry(0.2780731, "-", "identified", (0.25, 0.31))}
    additions = {"delay_s": ParameterEntry(0.0134, "s", "identified", (0.0119, 0.0150))}
    path = tmp_path / "p.toml"
    write_parameter_file(path, render_parameter_file(params, entries, additions, {"a": "b"}))
    read = read_parameter_file(path)
    assert read.parameters == params
    assert read.entries["layshaft_ratio"].interval == (0.25, 0.31)
    assert read.entries["lever_b"].source == "thesis 3.1.4: b/a = 1.5"
    assert read.additions["delay_s"].value == 0.0134
    assert read.meta == {"a": "b"}


def test_a_partial_file_keeps_the_other_defaults(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"parameters": {"bulk_modulus": {"value": 1.2e9, "unit": "Pa"}}}')
    assert read_parameter_file(path).parameters == thesis(bulk_modulus=1.2e9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[parameters.bulk_modulu]\nvalue = 1e9\n", "parameters.bulk_modulu: unknown plant"),
        ('[parameters.bulk_modulus]\nvalue = 1e9\nunit = "bar"\n', "parameters.bulk_modulus.unit"),
        ("[parameters.rotor_mass]\nvalue = -1.0\n", "parameters.rotor_mass: must be > 0 kg"),
        (
            "[parameters.rotor_mass]\nvalue = nan\n",
            "parameters.rotor_mass.value: must be a finite number",
        ),
        ("[parameters.rotor_mass]\nvalue = 1\ninterval = [2, 1]\n", "rotor_mass.interval"),
    ],
)
def test_bad_files_are_one_line_naming_the_field(tmp_path, text, message):
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(FileError) as info:
        read_parameter_file(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_file_overrides_are_the_values_that_differ_from_the_default():
    shipped = Path(__file__).resolve().parents[2] / "studies" / "data" / "identified-bench.toml"
    values = file_overrides(shipped)
    assert set(values) == {"layshaft_ratio", "lever_b"}
    assert values["lever_b"] == pytest.approx(1.48111, abs=1e-5)
    assert set(file_overrides(shipped, exclude=("layshaft_ratio",))) == {"lever_b"}


SHIPPED = Path(__file__).resolve().parents[2] / "studies" / "data" / "identified-bench.toml"


def test_model_show_takes_a_parameter_file(capsys):
    import json

    from swashlab.design.cli import main

    assert main(["model", "show", "1mass", "--params", str(SHIPPED), "--json"]) == 0
    rows = {r["name"]: r["value"] for r in json.loads(capsys.readouterr().out)["parameters"]}
    sheet = read_parameter_file(SHIPPED)
    assert rows["layshaft_ratio"] == sheet.entries["layshaft_ratio"].value
    assert rows["lever_b"] == sheet.entries["lever_b"].value
    # --param wins over the file
    assert (
        main(
            ["model", "show", "1mass", "--params", str(SHIPPED), "--param", "lever_b=1.5", "--json"]
        )
        == 0
    )
    rows = {r["name"]: r["value"] for r in json.loads(capsys.readouterr().out)["parameters"]}
    assert rows["lever_b"] == 1.5


def test_a_bad_parameter_file_on_the_command_line_is_one_line(tmp_path, capsys):
    from swashlab.design.cli import main

    bad = tmp_path / "p.toml"
    bad.write_text("[parameters.lever_b]\nvalue = -1\n")
    assert main(["model", "show", "1mass", "--params", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [
        f"swashlab: error: {bad}: parameters.lever_b: must be > 0 -, got -1.0"
    ]


def test_a_study_takes_a_parameter_file_and_keeps_its_design_variables(tmp_path):
    from swashlab.design.study.schema import load_study

    study_text = (SHIPPED.parents[1] / "max-bandwidth.toml").read_text()
    study_text = study_text.replace(
        '[model]\nkind = "3mass"\n', f'[model]\nkind = "3mass"\nparameters = "{SHIPPED}"\n'
    )
    assert "parameters =" in study_text
    path = tmp_path / "s.toml"
    path.write_text(study_text)
    study = load_study(path)
    sheet = read_parameter_file(SHIPPED)
    # K_ls is a design variable of the study: the study sets it, the file does not
    assert study.model.parameters == {"lever_b": sheet.entries["lever_b"].value}
    assert study.plant_parameters().lever_b == sheet.entries["lever_b"].value
