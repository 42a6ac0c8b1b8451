"""``[acceptance]``: the nonlinear check of a study's final candidates (tiny budgets)."""

from pathlib import Path

import pytest

from swashlab.design.study.run import load_result, run_study
from swashlab.design.study.schema import Study, StudyError, load_study
from swashlab.design.verify.nonlinear import accept_design
from swashlab.models import thesis
from swashlab.models.rig import RigParameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _study(results: Path, acceptance: dict | None) -> Study:
    """max-bandwidth.toml at 64 TPE trials, without its peak and margin constraints (so a tiny
    budget finds feasible designs on the pump-share line), with ``acceptance``."""
    data = load_study(STUDIES / "max-bandwidth.toml").to_dict()
    data["study"]["results"] = str(results)
    data["optimizer"] = {"method": "optuna-tpe", "trials": 64, "batch_size": 32}
    data.pop("compare", None)
    data["constraints"] = [
        c for c in data["constraints"] if c["metric"] not in ("peak_db", "phase_margin_deg")
    ]
    if acceptance is not None:
        data["acceptance"] = acceptance
    return Study.from_dict(data, source="acceptance.toml")


@pytest.fixture(scope="module")
def rejected(tmp_path_factory):
    results = tmp_path_factory.mktemp("acc") / "acc"
    criteria = {"bandwidth_ratio_min": 0.95, "collective_supply_pressure_min_mpa": 25.0}
    return results, run_study(_study(results, criteria), accept=accept_design)


def test_every_candidate_is_rejected_with_its_reason(rejected):
    _, record = rejected
    acceptance = record["acceptance"]
    rows = acceptance["candidates"]
    assert acceptance["evaluated"] and acceptance["accepted"] is None and len(rows) == 3
    pump = thesis().pump_flow * M3_PER_S_TO_L_PER_MIN
    floor = RigParameters.thesis().pump_full_flow_pressure / 1e6
    for row in rows:
        bandwidth, supply = row["checks"]
        # a 1 cm sine barely changes the bandwidth of these loops (rate limits are far)
        assert bandwidth["passed"] and 0.95 <= bandwidth["value"] <= 1.05
        # three FCAs on the pump-share line ask for more than the pump gives: the supply sags
        assert not supply["passed"] and supply["value"] < floor
        assert "peak demand" in supply["why"]
        demand = float(supply["why"].split("peak demand ")[1].split(" L/min")[0])
        assert demand > pump
        assert row["rejected_because"] == [supply["why"]] and not row["accepted"]
    best = record["best"]
    assert best["feasible_linear"] and not best["feasible"]
    assert best["variables"] == rows[0]["variables"]
    assert best["source"].endswith("no candidate passes [acceptance]")


def test_the_best_candidate_that_passes_becomes_the_best(rejected):
    results, first = rejected
    values = [row["checks"][1]["value"] for row in first["acceptance"]["candidates"]]
    assert max(values[1:]) > values[0]  # a slower candidate sags less
    bound = 0.5 * (values[0] + max(values[1:]))
    criteria = {"bandwidth_ratio_min": 0.95, "collective_supply_pressure_min_mpa": bound}
    # [acceptance] is not part of the plan: the run resumes the stored trials
    record = run_study(_study(results, criteria), accept=accept_design)
    rows = record["acceptance"]["candidates"]
    want = next(i for i, v in enumerate(values) if v >= bound)
    assert record["acceptance"]["accepted"] == want == len(rows) - 1
    assert [r["accepted"] for r in rows] == [False] * want + [True]
    assert rows[want]["checks"][1]["value"] == pytest.approx(values[want], rel=1e-9)
    best = record["best"]
    assert best["feasible"] and best["variables"] == rows[want]["variables"]
    assert best["acceptance"]["accepted"]
    assert best["objectives"] == first["acceptance"]["candidates"][want]["objectives"]


def test_without_the_nonlinear_check_the_record_says_so(tmp_path):
    study = _study(tmp_path / "n", {"bandwidth_ratio_min": 0.95})
    study = Study.from_dict({**study.to_dict(), "optimizer": {"method": "none"}})
    record = run_study(study)
    assert record["acceptance"] == {
        "criteria": {"amplitude_m": 0.01, "bandwidth_ratio_min": 0.95, "candidates": 3},
        "evaluated": False,
        "candidates": [],
    }


@pytest.mark.parametrize(
    ("acceptance", "message"),
    [
        ({}, "acceptance: needs bandwidth_ratio_min and/or collective_supply_pressure_min_mpa"),
        ({"bandwidth_ratio_min": 0.0}, "acceptance.bandwidth_ratio_min"),
        ({"bandwidth_ratio_min": 1.0, "candidates": 9}, "acceptance.candidates"),
        ({"collective_supply_pressure_min": 20.0}, "acceptance.collective_supply_pressure_min"),
    ],
)
def test_a_bad_acceptance_table_is_one_line_naming_the_field(tmp_path, acceptance, message):
    with pytest.raises(StudyError) as info:
        _study(tmp_path, acceptance)
    text = str(info.value)
    assert "\n" not in text and "acceptance.toml" in text and message in text, text


def test_study_run_on_the_command_line_evaluates_the_acceptance(tmp_path, capsys):
    from swashlab.design.cli import main

    text = (STUDIES / "max-bandwidth.toml").read_text()
    text = text.replace('method = "optuna+ipopt"', 'method = "none"')
    text = text.replace("thesis_strategies = true", "thesis_strategies = false")
    text += "\n[acceptance]\nbandwidth_ratio_min = 0.95\ncandidates = 1\n"
    path = tmp_path / "accept.toml"
    path.write_text(text.replace('name = "max-bandwidth"', 'name = "accept"', 1))
    assert main(["study", "run", str(path), "--no-progress"]) == 0
    record = load_result(tmp_path / "results" / "accept")
    acceptance = record["acceptance"]
    assert acceptance["evaluated"] and len(acceptance["candidates"]) <= 1
    for row in acceptance["candidates"]:
        (check,) = row["checks"]
        assert check["criterion"] == "bandwidth_ratio" and check["min"] == 0.95
