"""The report's "Default vs identified plant" section: one study on the default plant and on
the shipped identified set (``[model] parameters``), side by side with the changes."""

import json
from pathlib import Path

import pytest

from swashlab.design.report import write_report
from swashlab.design.report.calibration import calibration_pairs, calibration_rows
from swashlab.design.study.run import run_study
from swashlab.design.study.schema import load_study
from swashlab.models.parameter_files import read_parameter_file

SHIPPED = Path(__file__).resolve().parents[2] / "studies" / "data" / "identified-bench.toml"

STUDY = """\
[study]
name = "{name}"
seed = 7

[model]
kind = "2mass"
{parameters}

[optimizer]
method = "none"

[[constraints]]
metric = "sine_flow_l_per_min"
max = "pump_share"

[[constraints]]
metric = "sine_spool_opening_m"
max = "valve_max_opening"
"""


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    base = tmp_path_factory.mktemp("studies")
    (base / "default.toml").write_text(STUDY.format(name="plain", parameters=""))
    (base / "identified.toml").write_text(
        STUDY.format(name="plain-identified", parameters=f'parameters = "{SHIPPED}"')
    )
    default = run_study(load_study(base / "default.toml"))
    identified = run_study(load_study(base / "identified.toml"))
    return default, identified


def test_the_identified_study_pairs_with_the_default(pair):
    default, identified = pair
    unrelated = json.loads(json.dumps(default))
    unrelated["study"]["constraints"] = unrelated["study"]["constraints"][:1]
    pairs = calibration_pairs([identified, unrelated, default])
    assert len(pairs) == 1
    assert pairs[0][0] is default and pairs[0][1] is identified


def test_rows_hold_both_values_and_their_change(pair):
    default, identified = pair
    rows = calibration_rows(default, identified)
    sheet = read_parameter_file(SHIPPED)
    plant = {r["name"]: r for r in rows if r["kind"] == "plant"}
    assert plant["lever_b"]["calibrated"] == pytest.approx(sheet.entries["lever_b"].value)
    assert plant["lever_b"]["default"] == 1.5  # the thesis's b with a = 1
    assert plant["layshaft_ratio"]["calibrated"] == pytest.approx(
        sheet.entries["layshaft_ratio"].value
    )
    constraints = {r["name"]: r for r in rows if r["kind"] == "constraint"}
    before = {c["constraint"]: c["value"] for c in default["best"]["constraints"]}
    after = {c["constraint"]: c["value"] for c in identified["best"]["constraints"]}
    assert set(constraints) == set(after)
    for name, row in constraints.items():
        assert row["default"] == before[name] and row["calibrated"] == after[name]
        assert row["change"] == pytest.approx(after[name] - before[name])
    # the identified set (K_ls 0.278 instead of 0.147: a faster loop) changes the usage
    flow = next(r for n, r in constraints.items() if n.startswith("sine_flow"))
    assert abs(flow["relative_change"]) > 0.01


def test_the_report_shows_the_side_by_side_section(pair, tmp_path):
    default, identified = pair
    out = write_report([default, identified], tmp_path / "report")
    md = (out / "report.md").read_text()
    assert "## Default vs identified plant" in md
    assert "### plain → plain-identified" in md
    summary = json.loads((out / "summary.json").read_text())
    (entry,) = summary["calibration"]
    assert entry["default"] == "plain" and entry["calibrated"] == "plain-identified"
