"""The thesis's step tests replayed on the rig reach its swashplate angles; the CLI prints them."""

import json

import pytest

from swashlab.design.cli import main
from swashlab.models import thesis
from swashlab.models.kinematics import BENCH_STEP_TESTS
from swashlab.models.replay import Rig, replay_step

RIG = Rig(thesis())


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "axis", "thesis_deg"),
    [("FWD_CYC", "pitch", 4.95), ("LEFT_CYC", "roll", -2.86), ("RIGHT_CYC", "roll", 2.86)],
)
def test_step_tests_reach_the_thesis_angles_within_1_percent(name, axis, thesis_deg):
    r = replay_step(RIG, name)
    assert r.ok, r.reason
    value = r.pitch_deg if axis == "pitch" else r.roll_deg
    assert value == pytest.approx(thesis_deg, rel=0.01)
    # each cylinder settles at −(b/a)·x_i (thesis 3.1.4) less the leakage droop under 5 kN
    for (fca, metrics), x_i in zip(r.fcas.items(), BENCH_STEP_TESTS[name], strict=True):
        assert metrics.final_m == pytest.approx(-1.5 * x_i, abs=1e-4), fca
    assert r.usage.min_supply_pressure_pa > 20.1e6  # the pump keeps up with one cyclic step
    assert not r.usage.cavitation


def test_bench_replay_cli_prints_the_bench_values_beside_the_model(capsys):
    assert main(["bench", "replay", "LOW_F", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["sines"]
    assert row["bench_amplitude_db"] == -0.05 and row["bench_phase_lag_deg"] == 1.96
    assert row["amplitude_error_db"] == pytest.approx(
        row["model_amplitude_db"] - row["bench_amplitude_db"]
    )
    # the default K_ls is fitted to exactly this test's phase (parameters.py): a few 0.1°
    assert abs(row["phase_error_deg"]) < 0.3


def test_bench_replay_unknown_test_is_one_line_and_exit_2(capsys):
    assert main(["bench", "replay", "NOPE"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.strip().count("\n") == 0 and "NOPE" in err
