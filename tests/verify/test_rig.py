"""The nonlinear rig: small-signal agreement with the linear model, the pump, failed runs."""

import math

import numpy as np
import pytest

from swashlab.models import linear_model, thesis
from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.errors import BadInput
from swashlab.models.extraction import response
from swashlab.models.replay import Rig, replay_sine
from swashlab.models.rig import RigParameters
from swashlab.models.runs import Waveform

P = thesis()
RIG = Rig(P)


@pytest.mark.slow
def test_small_signal_sine_tests_equal_the_linear_model():
    # 0.1 mm pilot, no load, Forward FCA driven, Left and Right at rest on the same pump: the
    # valve, chamber and pump nonlinearities are second order in the amplitude, so the
    # extraction must equal Merritt's linear model at the rig's operating point (P_S at the
    # quiescent point of the pump's regulation line) within 0.05 dB and 0.5°.
    settle = 0.5
    for test in BENCH_SINE_TESTS.values():
        f = test.frequency_hz
        result = RIG.run(settle + 2.0 / f, {"F.x_i": Waveform(0.0, 1e-4, f)})
        assert result.ok, result.reason
        supply = float(result["P_S"][0])
        linear = linear_model("1mass").numeric(P.replace(supply_pressure=supply))
        g = linear.frequency_response([f])[0, 0, 0]  # x_p / x_i
        h = response(result.time, result["F.x_p"], result.inputs["F.x_i"], f, settle_s=settle)
        assert 20 * math.log10(abs(h) / abs(g)) == pytest.approx(0.0, abs=0.05), test.name
        assert math.degrees(np.angle(h / g)) == pytest.approx(0.0, abs=0.5), test.name


def test_quiescent_supply_sits_on_the_pump_regulation_line():
    result = RIG.run(0.2, {})
    assert result.ok, result.reason
    rig = RigParameters.thesis()
    demand = float(result["Q_demand"][-1])  # the three FCAs' null leakage
    expected = (
        rig.pump_zero_flow_pressure
        - (rig.pump_zero_flow_pressure - rig.pump_full_flow_pressure) * demand / P.pump_flow
    )
    assert float(result["P_S"][-1]) == pytest.approx(expected, rel=1e-9)
    assert 0 < demand * 6e4 < 0.5  # L/min: leakage only


def test_a_non_positive_chamber_volume_is_a_failed_result_with_its_reason():
    rig = Rig(P.replace(chamber_volume=P.piston_area * P.piston_half_stroke * 0.5))
    replay = replay_sine(rig, "LOW_F")
    assert not replay.ok
    assert "chamber volume" in replay.reason
    assert math.isnan(replay.amplitude_db)


def test_a_load_the_fca_cannot_hold_is_a_failed_result_with_its_reason():
    # 50 kN against A_P·(P_S − P_R) ≈ 14.8 kN: no equilibrium exists
    result = RIG.run(1.0, {"F.F_ext": Waveform(-5e4)})
    assert not result.ok
    assert "no equilibrium" in result.reason


def test_rig_parameters_are_checked_like_the_datasheet():
    with pytest.raises(BadInput, match="supply_volume"):
        RigParameters.thesis(supply_volume=-1.0)
    with pytest.raises(BadInput, match="pump_zero_flow_pressure"):
        RigParameters.thesis(pump_zero_flow_pressure=19e6)
