"""``swashlab verify`` on the main study's best design (max-bandwidth-extended, --quick)."""

import json
from pathlib import Path

import pytest

from swashlab.design.cli import main

BEST = json.loads((Path(__file__).parent / "best_design.json").read_text())


@pytest.mark.slow
def test_verify_reports_large_signal_bandwidth_and_the_collective_supply(tmp_path, capsys):
    # a result folder holding the best design exactly as `study run` recorded it
    (tmp_path / "result.json").write_text(json.dumps({"best": {"design": BEST["design"]}}))
    assert main(["verify", str(tmp_path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["linear_bandwidth_hz"] == pytest.approx(BEST["linear_bandwidth_hz"], rel=1e-6)
    # large signal at 1 cm: within 5 % of the linear bandwidth
    assert data["large_signal_bandwidth_hz"] == pytest.approx(BEST["linear_bandwidth_hz"], rel=0.05)
    checks = {c["name"]: c for c in data["checks"]}
    collective = checks["collective"]
    assert collective["ok"]
    # the linear proxy: one pump share per FCA at the bandwidth, three for a collective input
    assert collective["linear"]["peak_flow_demand_l_per_min"] == pytest.approx(
        3 * BEST["sine_flow_l_per_min"], rel=1e-6
    )
    demand = collective["numbers"]["peak_flow_demand_l_per_min"]
    minimum = collective["numbers"]["min_supply_pressure_mpa"]
    # the verdict follows the pump: above its 59.2 L/min the supply sags below 20.1 MPa
    assert (demand > 59.2) == (minimum < 20.1)
    assert collective["passed"] == (
        minimum >= 20.1 - 0.01 and not collective["numbers"]["cavitation"]
    )
    assert ("does NOT hold" in collective["verdict"]) == (minimum < 20.1 - 0.01)
    # the 1 cm step: the linear model's 3.56 mm of spool is cut to the valve's 1 mm
    step = checks["step"]
    assert step["linear"]["peak_spool_opening_mm"] == pytest.approx(
        BEST["step_spool_opening_m"] * 1e3, rel=1e-6
    )
    assert step["numbers"]["peak_spool_opening_mm"] == pytest.approx(1.0, abs=1e-3)


def test_verify_without_a_design_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "result.json").write_text(json.dumps({"best": None}))
    assert main(["verify", str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "best" in err and err.strip().count("\n") == 0
