"""The FCA's dynamic stiffness |F_ext/x_p|(jω) against Merritt's closed form (1-mass)."""

import numpy as np
import pytest

from swashlab.design.analysis.evaluation import Design
from swashlab.design.verify.stiffness import dynamic_stiffness, load_metrics
from swashlab.models import thesis
from swashlab.models.hydraulics import flow_gain, flow_pressure_coefficient

P = thesis()


def _merritt(f_hz):
    # M s² x = A·P_L − B s x − K x + F;  C_h s P_L = −K_q k x − K_ce P_L − A s x  (pilot at rest,
    # x_v = −k·x with k = K_ls·a/(a+b)): F/x = M s² + B s + K + A (K_q k + A s)/(C_h s + K_ce)
    s = 2j * np.pi * np.asarray(f_hz)
    kq, kc = float(flow_gain(P)), float(flow_pressure_coefficient(P))
    k = P.layshaft_ratio * P.lever_a / (P.lever_a + P.lever_b)
    c_h = 2 * P.chamber_volume / (4 * P.bulk_modulus)
    kce = kc + P.internal_leakage
    a = P.piston_area
    m, b = P.one_mass_total_mass, P.one_mass_load_damping
    stiffness = (
        m * s**2 + b * s + P.one_mass_load_stiffness + a * (kq * k + a * s) / (c_h * s + kce)
    )
    return np.abs(stiffness)


def test_dynamic_stiffness_equals_the_closed_form():
    design = Design("1mass", P)
    f = np.geomspace(0.01, 300.0, 60)
    np.testing.assert_allclose(dynamic_stiffness(design, f), _merritt(f), rtol=1e-8)


def test_minimum_over_the_band_is_the_closed_form_minimum():
    design = Design("1mass", P)
    metrics = load_metrics(design, band_hz=(0.1, 200.0), frequencies_hz=(1.0, 4.0))
    fine = np.geomspace(0.1, 200.0, 200001)
    reference = _merritt(fine)
    assert metrics.min_n_per_m == pytest.approx(reference.min(), rel=1e-6)
    assert metrics.min_frequency_hz == pytest.approx(fine[np.argmin(reference)], rel=1e-3)
    assert metrics.at_hz[4.0] == pytest.approx(float(_merritt(4.0)), rel=1e-8)
