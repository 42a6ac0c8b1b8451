"""Load metrics (dynamic stiffness |F_ext/y|) against python-control, scipy and Merritt's form."""

import math

import control
import numpy as np
import pytest

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.analysis.load import LOAD_KEYS, band_minimum
from swashlab.design.analysis.registry import REGISTRY
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis
from swashlab.models.hydraulics import flow_gain, flow_pressure_coefficient

P = thesis()
STRUCTURE = ControllerStructure(sca="PI", feedback_actuator="servo")


def exact_metric(ev, metric: str, output: str) -> float:
    return REGISTRY.exact_value(ev, metric, output)


FINE = np.geomspace(0.1, 20.0, 100001)


def _control_stiffness(design: Design, output: str, f_hz: np.ndarray) -> np.ndarray:
    """|F_ext/output| from python-control's frequency response of the same closed loop."""
    a, b, c, d = design.state_space().channel(output, "F_ext")
    sys = control.ss(a, b, c, d)
    mag = np.ravel(control.frequency_response(sys, 2 * np.pi * f_hz).magnitude)
    assert mag.shape == f_hz.shape
    return 1.0 / mag


@pytest.mark.parametrize(
    ("kind", "output"), [("2mass", "x_p"), ("2mass", "x_R"), ("3mass", "x_p"), ("3mass", "x_R")]
)
def test_exact_metrics_equal_python_control(kind, output):
    design = Design(kind, P, STRUCTURE, ControllerParameters.default(sca_kp=1.0, sca_ki=5.0))
    ev = evaluate(design)
    value = exact_metric(ev, "load_stiffness_min_n_per_m", output)
    f_min = ev.load[output]["load_stiffness_min_hz"]
    # python-control on the whole band, and finely around the minimum found
    coarse = _control_stiffness(design, output, np.geomspace(0.1, 20.0, 801))
    zoom = _control_stiffness(design, output, np.geomspace(f_min / 1.01, f_min * 1.01, 2001))
    assert value <= min(coarse.min(), zoom.min()) * (1 + 1e-9)
    assert value == pytest.approx(zoom.min(), rel=1e-9)
    a, b, c, d = design.state_space().channel(output, "F_ext")
    for f in (1.0, 10.0):
        # an independent dense solve c (jωI − A)⁻¹ b + d
        g = c @ np.linalg.solve(2j * np.pi * f * np.eye(a.shape[0]) - a, b) + d
        got = exact_metric(ev, f"load_stiffness_n_per_m_at_{f:g}hz", output)
        assert got == pytest.approx(1.0 / abs(g), rel=1e-9)
        assert got == pytest.approx(_control_stiffness(design, output, np.array([f]))[0], rel=1e-9)


def _merritt(f_hz):
    # 1-mass FCA, pilot at rest (x_v = -k x): F/x = M s^2 + B s + K + A (K_q k + A s)/(C_h s + K_ce)
    s = 2j * np.pi * np.asarray(f_hz)
    kq, kc = float(flow_gain(P)), float(flow_pressure_coefficient(P))
    k = P.layshaft_ratio * P.lever_a / (P.lever_a + P.lever_b)
    c_h = 2 * P.chamber_volume / (4 * P.bulk_modulus)
    kce = kc + P.internal_leakage
    a = P.piston_area
    m, b = P.one_mass_total_mass, P.one_mass_load_damping
    return np.abs(
        m * s**2 + b * s + P.one_mass_load_stiffness + a * (kq * k + a * s) / (c_h * s + kce)
    )


def test_one_mass_study_metrics_equal_merritts_hydraulic_stiffness():
    ev = evaluate(Design("1mass", P))
    assert exact_metric(ev, "load_stiffness_n_per_m_at_1hz", "x_p") == pytest.approx(
        float(_merritt(1.0)), rel=1e-8
    )
    # at low frequency the stiffness is Merritt's A·K_q·k/K_ce (the spring term is tiny)
    kce = float(flow_pressure_coefficient(P)) + P.internal_leakage
    k = P.layshaft_ratio * P.lever_a / (P.lever_a + P.lever_b)
    static = P.piston_area * float(flow_gain(P)) * k / kce + P.one_mass_load_stiffness
    assert float(_merritt(1e-4)) == pytest.approx(static, rel=1e-6)
    value = exact_metric(ev, "load_stiffness_min_n_per_m", "x_p")
    assert value == pytest.approx(_merritt(FINE).min(), rel=1e-7)


def test_band_minimum_finds_a_known_minimum_between_grid_points():
    f0 = np.array([0.37, 3.3, 17.0])  # each row's minimum, off the log grid

    def bowl(f):
        return 5.0 + np.log(f / f0[:, None]) ** 2

    value, at = band_minimum(bowl, 3, (0.1, 20.0), 50)
    np.testing.assert_allclose(value, 5.0, rtol=1e-14)
    np.testing.assert_allclose(at, f0, rtol=1e-6)


def test_batched_load_metrics_equal_the_exact_path():
    variables = ("layshaft_ratio", "sca_kp", "sca_ki")
    batch = BatchEvaluator(
        "3mass", STRUCTURE, P, ControllerParameters.default(), variables, load=True
    )
    rows = np.array([[0.147, 0.5, 2.0], [0.3, 2.0, 10.0], [0.05, 0.0, 0.5], [5.0, 0.0, 0.5]])
    out = batch.evaluate(rows)
    assert set(batch.keys) == set(out)
    checked = 0
    for i, row in enumerate(rows):
        design = Design(
            "3mass",
            thesis(layshaft_ratio=row[0]),
            STRUCTURE,
            ControllerParameters.default(sca_kp=row[1], sca_ki=row[2]),
        )
        ev = evaluate(design)
        for output in ("x_p", "x_R"):
            for key in LOAD_KEYS:
                want = exact_metric(ev, key, output)
                got = out[f"{output}.{key}"][i]
                if not ev.stable:
                    assert math.isnan(got) and math.isnan(want)
                    continue
                assert got == pytest.approx(want, rel=1e-9)
                checked += 1
    assert not out["stable"][3] and checked == 3 * 2 * len(LOAD_KEYS)


def test_load_metrics_are_study_objectives_but_not_sweep_columns():
    for key in LOAD_KEYS:
        assert key in REGISTRY.objective_metrics and key in REGISTRY.constraint_metrics
        assert REGISTRY.batch_key(key, "x_p") == f"x_p.{key}"
        assert REGISTRY.sweep_key(key, "x_p") is None
