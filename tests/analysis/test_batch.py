"""The batched evaluation against the one-at-a-time reference path, sample by sample."""

import numpy as np
import pytest

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis

P, Q = thesis(), ControllerParameters.default()
CASES = [
    (
        "3mass",
        ControllerStructure(sca="PI", feedback_actuator="servo"),
        ("layshaft_ratio", "sca_kp", "sca_ki", "f2_f1"),
        [0.05, 0.0, 0.2, 0.0],
        [0.4, 3.0, 30.0, 1.5],
    ),
    (
        "2mass",
        ControllerStructure(sca="P", rotor_velocity_feedback=True, pressure_feedback=True),
        ("layshaft_ratio", "sca_kp", "rotor_velocity_gain", "pressure_feedback_gain"),
        [0.05, 0.0, -0.1, -1e-9],
        [0.4, 3.0, 0.1, 1e-9],
    ),
]


@pytest.mark.parametrize("kind, structure, names, low, high", CASES)
def test_batch_matches_one_at_a_time_to_1e_9(kind, structure, names, low, high):
    # Both paths share the CasADi model; the batched one uses Function.map, modal residues and
    # vectorised root refinement, the reference brentq on exact responses. 1e-9 relative (the
    # phase margin 1e-8: the batched path finds its crossovers where Re T = -1/2 on the closed
    # loop, the reference where |L| = 1 on the loop broken at the valve).
    rng = np.random.default_rng(5)
    values = np.array(low) + rng.uniform(size=(30, len(names))) * (np.array(high) - np.array(low))
    out = BatchEvaluator(kind, structure, P, Q, names).evaluate(values)
    checked = 0
    for k, row in enumerate(values):
        mapping = dict(zip(names, row, strict=True))
        plant = {n: v for n, v in mapping.items() if n in P.names()}
        ctrl = {n: v for n, v in mapping.items() if n not in P.names()}
        ev = evaluate(Design(kind, P.replace(**plant), structure, Q.replace(**ctrl)))
        assert bool(out["stable"][k]) == ev.stable, row
        if not ev.stable:
            continue
        checked += 1
        for output, ch in ev.channels.items():
            for key in ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_db"):
                assert out[f"{output}.{key}"][k] == pytest.approx(
                    getattr(ch, key), rel=1e-9, abs=1e-9
                ), (key, row)
            if ch.has_peak:
                assert out[f"{output}.peak_hz"][k] == pytest.approx(ch.peak_hz, rel=1e-9)
            assert out[f"{output}.phase_deg"][k] == pytest.approx(ch.phase_deg, abs=1e-8)
        assert out["phase_margin_deg"][k] == pytest.approx(ev.margins.phase_margin_deg, rel=1e-8)
        for signal, key in (
            ("x_v", "spool_opening_m"),
            ("Q_L", "flow_l_per_min"),
            ("x_p", "piston_travel_m"),
        ):
            expected = ev.sine_usage.peaks[signal] * (6e4 if signal == "Q_L" else 1.0)
            assert out[f"sine.{key}"][k] == pytest.approx(expected, rel=1e-9)
    assert checked >= 10


def test_unstable_samples_are_nan_and_do_not_spoil_the_batch():
    structure = ControllerStructure(feedback_actuator="servo")
    batch = BatchEvaluator("3mass", structure, P, Q, ("f2_f1",))
    out = batch.evaluate(np.array([[0.0], [3.0], [0.2]]))
    assert list(out["stable"]) == [True, False, True]
    assert np.isnan(out["x_R.bandwidth_hz"][1]) and np.isnan(out["phase_margin_deg"][1])
    assert np.isfinite(out["x_R.bandwidth_hz"][[0, 2]]).all()


def test_marginal_samples_are_unstable_with_no_margin():
    # A PI block with K_I = 0 leaves an integrator at 0: not asymptotically stable, so every
    # metric is nan (this once sent the certified margin search into an endless refinement).
    batch = BatchEvaluator("3mass", ControllerStructure(sca="PI"), P, Q, ("sca_kp",))
    out = batch.evaluate(np.array([[0.5], [1.0]]))
    assert not out["stable"].any()
    assert np.isnan(out["phase_margin_deg"]).all() and np.isnan(out["x_R.phase_deg"]).all()


def test_bad_values_are_rejected():
    batch = BatchEvaluator("2mass", ControllerStructure(), P, Q, ("layshaft_ratio",))
    with pytest.raises(ValueError, match="columns"):
        batch.evaluate(np.ones((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        batch.evaluate(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="not a parameter"):
        BatchEvaluator("2mass", ControllerStructure(), P, Q, ("rotor_mas",))
