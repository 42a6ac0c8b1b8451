"""Numerical proofs of the thesis errata recorded in docs/thesis-errata.md.

Every test recomputes what the thesis prints and what the corrected form gives, with swashlab's
default parameters (:func:`swashlab.models.thesis`), and asserts numbers that change if the
erratum or the correction were wrong. Matrix errata are checked in the thesis's own state basis:
the swashlab linear model is mapped by a change of variables ``T`` (``A_th = T·A·T⁻¹``, or
``T·A·T⁺`` when the thesis drops the rigid-body translation) and must equal the corrected thesis
matrix, while the printed matrix differs from it exactly at the erratum entries.

Symbols of the thesis in swashlab terms (docs/thesis-errata.md, "Conventions"): C = V_0/β,
R = 1/C_ip, K_vf = K_q, K_pf = 2·K_c; 1-/2-mass models: P_C = −P_L and x_v(thesis) = −x_v;
3-mass model: P_C = P_L and x_v(thesis) = x_v; V = v_p; x_i and F_F = F_ext unchanged.

The eq. 2.137 and 2.138 errata are tested in tests/models/test_kinematics.py
(``test_thesis_eq_2_137_sign_erratum``, ``test_thesis_eq_2_138_erratum``).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from swashlab.models import PlantParameters, linear_model, nonlinear_model, thesis
from swashlab.models import hydraulics as hyd
from swashlab.models.bench import BENCH_SINE_TESTS
from swashlab.models.kinematics import (
    BENCH_STEP_TESTS,
    DEFAULT_GEOMETRY,
    fca_inputs_to_displacements,
    swashplate_attitude,
)
from swashlab.models.simulation import null_state

ERRATA_DOC = Path(__file__).resolve().parents[2] / "docs" / "thesis-errata.md"

P = thesis()
# The thesis's 2-/3-mass models have no piston-to-ground seal friction; swashlab's B_P is
# zeroed wherever a swashlab matrix is compared entry by entry with a thesis matrix.
P_NO_SEAL = thesis(piston_viscous_friction=0.0)
# The thesis's 1-mass basis uses F_K1 = K_1·x_p, undefined for swashlab's force-controlled load
# (K_1 = 0); any K_1 > 0 makes the comparison exact, 1e5 N/m is a stiff-ish bench structure.
K1 = 1e5
P_SPRING = thesis(one_mass_load_stiffness=K1)

# Matrix comparisons: both sides are float64 assemblies of the same products and a similarity
# transform with a well-conditioned T (rounding ~1e-15 relative). 1e-11 leaves four decades of
# margin; every erratum changes an entry by at least 100 % (a sign or a missing term).
MATRIX_RTOL = 1e-11


def _si(ss) -> tuple[np.ndarray, np.ndarray]:
    """SI state matrices from swashlab's scaled ones: x_si = diag(scale)·x."""
    s = np.array([state.scale for state in ss.states])
    return ss.A * s[:, None] / s[None, :], ss.B * s[:, None]


def _index(ss) -> dict[str, int]:
    return {state.name: i for i, state in enumerate(ss.states)}


def _symbols(p: PlantParameters) -> SimpleNamespace:
    """The thesis's symbols evaluated with swashlab's parameters."""
    c = p.chamber_volume / p.bulk_modulus
    kvf = p.flow_gain
    a, b = p.lever_a, p.lever_b
    return SimpleNamespace(
        C=c,
        R=1.0 / p.internal_leakage,
        Kvf=kvf,
        Kpf=2.0 * float(hyd.flow_pressure_coefficient(p)),
        AP=p.piston_area,
        a=a,
        b=b,
        Kls=p.layshaft_ratio,
        g=2.0 * kvf * p.layshaft_ratio / ((a + b) * c),  # 2·K_vf·K_ls/((a+b)·C)
    )


def _assert_same_matrix(actual, expected, magnitudes, rtol: float = MATRIX_RTOL) -> None:
    """Equal state matrices, compared after scaling each state by its typical size.

    Scaling makes the entries dimensionless and of comparable size, so the absolute part of
    the tolerance (rtol x largest scaled entry) is meaningful for the structural zeros too.
    """
    d = np.asarray(magnitudes, dtype=float)
    act = actual * d[None, :] / d[:, None]
    exp = expected * d[None, :] / d[:, None]
    np.testing.assert_allclose(act, exp, rtol=rtol, atol=rtol * np.abs(exp).max())


def _differing_entries(printed: np.ndarray, corrected: np.ndarray) -> list[tuple[int, int]]:
    """1-based (row, column) of the entries where the printed matrix is wrong."""
    wrong = ~np.isclose(printed, corrected, rtol=1e-9, atol=0.0)
    return [(int(i) + 1, int(j) + 1) for i, j in np.argwhere(wrong)]


def _max_real(a: np.ndarray) -> float:
    return float(np.linalg.eigvals(a).real.max())


def _energy_rate_bound(a: np.ndarray, stored: np.ndarray) -> float:
    """Largest eigenvalue of W^-½(W·A + Aᵀ·W)W^-½ [1/s] for the energy x'Wx/2.

    ≤ 0 for a passive (lossless or dissipative) system; > 0 when some state direction makes
    energy out of nothing.
    """
    w = np.diag(stored)
    q = w @ a + a.T @ w
    r = np.diag(1.0 / np.sqrt(stored))
    return float(np.linalg.eigvalsh(r @ q @ r).max())


def _dc(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return -c @ np.linalg.solve(a, b)


# --------------------------------------------------------------------------------------------
# Errata 1 and 2: fluid and leakage parameters (thesis 2.4.1, 2.4.2)


def test_erratum_01_eq_2_132_capacitance_exponent():
    # Erratum 1: C = A_P·x/β = 7e-4·0.1/1.4e9 = 5e-14 m⁵/N; the printed 1.4e-9 gives 5e4.
    printed_result = 5e-13
    corrected = 7e-4 * 0.1 / 1.4e9
    assert corrected == pytest.approx(5e-14, rel=1e-12)
    assert 7e-4 * 0.1 / 1.4e-9 == pytest.approx(5e4, rel=1e-12)  # the printed divisor
    assert printed_result / corrected == pytest.approx(10.0, rel=1e-12)  # neither matches
    # swashlab: V_0/β with β = 1.379e9 (table 3.2) is 1.5 % above the eq. 2.132 value.
    c = P.chamber_volume / P.bulk_modulus
    assert c == pytest.approx(7e-5 / 1.379e9, rel=1e-12)
    assert c / corrected == pytest.approx(1.4 / 1.379, rel=1e-12)


def test_erratum_02_eq_2_133_leakage_units_and_exponent():
    # Erratum 2: 4 in³/min is 65.5 cm³/min (not mm³/min) ≈ 1.09e-6 m³/s; R ≈ 1.88e13 Pa·s/m³.
    inch = 0.0254
    q_exact = 4 * inch**3 / 60.0
    assert q_exact == pytest.approx(1.0925e-6, rel=1e-4)
    assert 65.5e-6 / 60.0 == pytest.approx(q_exact, rel=1e-3)  # 65.5 cm³/min: 4 in³ = 65.55 cm³
    assert 65.5e-9 / 60.0 == pytest.approx(q_exact / 1000.0, rel=1e-3)  # mm³ is 1000x too small
    assert 3000 * 6894.757 == pytest.approx(20.7e6, rel=2e-3)  # "3000 psi" is the 20.7 MPa
    r_printed_flow = 20.7e6 / 1.1e-6  # the thesis's rounded 1.1e-6 m³/s
    r_exact_flow = 20.7e6 / q_exact
    assert r_printed_flow == pytest.approx(1.8818e13, rel=1e-4)
    assert r_exact_flow == pytest.approx(1.8947e13, rel=1e-4)  # 0.7 % above: rounding of 1.1
    assert math.log10(r_printed_flow / 1.91e-13) == pytest.approx(26.0, abs=0.01)  # exponent
    assert 21e6 / 1.1e-6 == pytest.approx(1.91e13, rel=1e-3)  # the mantissa fits 21 MPa, not 20.7
    # swashlab's default leakage is the reciprocal of the rounded-flow value, 1.88e13 (3 digits).
    assert 1.0 / P.internal_leakage == pytest.approx(1.88e13, rel=1e-12)
    assert P.internal_leakage == pytest.approx(1.0 / r_printed_flow, rel=1e-3)


# --------------------------------------------------------------------------------------------
# Erratum 3: valve linearisation (thesis 2.2.1, eqs. 2.36-2.44)

RHO, CD, W = P.fluid_density, P.discharge_coefficient, P.valve_area_gradient
PS, PR = P.supply_pressure, P.tank_pressure
P0 = 0.5 * (PS + PR)


def _q_supply(xv: float, p1: float) -> float:
    """Eq. 2.36: supply -> chamber edge, Q = C_d·w·x_v·sqrt(2(P_S − P_1)/ρ)."""
    return CD * W * xv * math.sqrt(2.0 * (PS - p1) / RHO)


def _q_return(xv: float, p1: float) -> float:
    """Chamber -> tank edge (Q_2 of eq. 2.43), Q = C_d·w·x_v·sqrt(2(P_1 − P_R)/ρ)."""
    return CD * W * xv * math.sqrt(2.0 * (p1 - PR) / RHO)


def _d_dx(f, xv, p1, h=1e-7):
    return (f(xv + h, p1) - f(xv - h, p1)) / (2 * h)


def _d_dp(f, xv, p1, h=1e2):
    return (f(xv, p1 + h) - f(xv, p1 - h)) / (2 * h)


def test_erratum_03a_eqs_2_39_2_43_pressure_drop_in_flow_gain():
    # Erratum 3a: ∂Q_1/∂x_v has √(P_S − P_1) (2.39 prints P_1 − P_R); ∂Q_2/∂x_v has √(P_A − P_R)
    # (2.43 prints P_S − P_A). Equal at the mid-pressure null, so test at P_1 = P_R + 0.8ΔP.
    # Q is linear in x_v (exact FD) and smooth in P here; FD error ≲ 1e-9, tolerance 1e-7.
    p1 = PR + 0.8 * (PS - PR)
    printed_2_39 = CD * W * math.sqrt(2.0 / RHO * (p1 - PR))
    correct_2_39 = CD * W * math.sqrt(2.0 / RHO * (PS - p1))
    assert _d_dx(_q_supply, 0.5e-3, p1) == pytest.approx(correct_2_39, rel=1e-7)
    assert printed_2_39 / correct_2_39 == pytest.approx(2.0, rel=1e-12)  # √(0.8/0.2)
    printed_2_43 = CD * W * math.sqrt((PS - p1) / RHO)
    correct_2_43 = CD * W * math.sqrt(2.0 * (p1 - PR) / RHO)
    assert _d_dx(_q_return, 0.5e-3, p1) == pytest.approx(correct_2_43, rel=1e-7)
    assert correct_2_43 / printed_2_43 == pytest.approx(math.sqrt(2.0 * 0.8 / 0.2), rel=1e-12)


def test_erratum_03b_eqs_2_40_2_41_sign_and_dropped_factor_2():
    # Erratum 3b: 2.40 lacks the minus of ∂Q_1/∂P_1; 2.41/2.43 drop the 2 under the roots, so
    # K_vf comes out 1/√2 and K_pf √2 times the Taylor coefficients at (x_v0, P_0).
    xv0 = 1e-3  # the thesis's vicinity point
    area = W * xv0  # A_v = H·x_v
    dq_dp = _d_dp(_q_supply, xv0, P0)
    assert dq_dp < 0  # more chamber pressure, less inflow
    printed_2_40 = CD * area / math.sqrt(2.0 * RHO * (PS - P0))
    assert dq_dp == pytest.approx(-printed_2_40, rel=1e-7)  # right magnitude, wrong sign
    kvf_printed = CD * W * math.sqrt((PS - P0) / RHO)  # eq. 2.41
    kpf_printed = CD * area / math.sqrt(RHO * (PS - P0))  # eq. 2.41
    kvf_taylor = _d_dx(_q_supply, xv0, P0)
    assert kvf_printed / kvf_taylor == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-7)
    assert kpf_printed / -dq_dp == pytest.approx(math.sqrt(2.0), rel=1e-7)
    # At the mid-pressure null the corrected K_vf is Merritt's K_q, swashlab's flow_gain.
    assert kvf_taylor == pytest.approx(P.flow_gain, rel=1e-7)


def test_erratum_03c_linearisation_point_is_the_full_opening():
    # Erratum 3c: x_v0 = 1e-3 m is the spool's full opening, not the null of a critically
    # lapped valve: one edge then passes more than the FCA's pump share, and K_pf there is
    # ~500x the null value, which sets the valve damping.
    xv0 = 1e-3
    q = _q_supply(xv0, P0)
    assert xv0 == P.valve_max_opening
    assert q == pytest.approx(P.flow_gain * xv0, rel=1e-12)
    assert q / P.pump_flow_per_fca == pytest.approx(1.444, rel=1e-3)  # 28.5 vs 19.7 L/min
    assert q / P.piston_area == pytest.approx(0.678, rel=1e-3)  # m/s: slewing, not at rest
    kpf_at_xv0 = -_d_dp(_q_supply, xv0, P0)
    kpf_null = 2.0 * float(hyd.flow_pressure_coefficient(P))  # 4-edge null leakage, x_0 = 1 µm
    assert kpf_at_xv0 / kpf_null == pytest.approx(500.0, rel=1e-6)  # = x_v0 / (2·x_0)
    assert kpf_at_xv0 * (1.0 / P.internal_leakage) == pytest.approx(433.3, rel=1e-3)
    assert kpf_null * (1.0 / P.internal_leakage) == pytest.approx(0.8667, rel=1e-3)


def test_merritt_coefficients_are_the_null_derivatives_of_the_four_edge_valve():
    # Supports erratum 3: swashlab's K_q and K_c (hydraulics module) are the null slopes of
    # Q_L = (Q_A − Q_B)/2 of four edges with null opening x_0; K_pf = −∂Q_A/∂P_A = 2·K_c.
    x0 = P.valve_null_opening

    def q_chamber(xv, p_in, sign):
        # flow into a chamber at p_in; sign +1: chamber A (opened to supply by x_v > 0)
        open_s = x0 + max(sign * xv, 0.0)
        open_t = x0 + max(-sign * xv, 0.0)
        return (
            CD
            * W
            * (
                open_s * math.sqrt(2 * (PS - p_in) / RHO)
                - open_t * math.sqrt(2 * (p_in - PR) / RHO)
            )
        )

    def q_load(xv, pl):
        return 0.5 * (q_chamber(xv, P0 + pl / 2, +1) - q_chamber(xv, P0 - pl / 2, -1))

    # Central differences straddle the kink of max(): the mean slope is the smoothed model's.
    kq = (q_load(1e-8, 0.0) - q_load(-1e-8, 0.0)) / 2e-8
    kc = -(q_load(0.0, 1e2) - q_load(0.0, -1e2)) / 2e2
    kpf = -(q_chamber(0.0, P0 + 1e2, +1) - q_chamber(0.0, P0 - 1e2, +1)) / 2e2
    assert kq == pytest.approx(P.flow_gain, rel=1e-7)
    assert kc == pytest.approx(float(hyd.flow_pressure_coefficient(P)), rel=1e-7)
    assert kpf == pytest.approx(2.0 * kc, rel=1e-7)


# --------------------------------------------------------------------------------------------
# Errata 4-8: the linear state-space matrices (thesis 2.2.2-2.3.2, appendix B)


def _eq_2_74(p: PlantParameters, printed: bool) -> tuple[np.ndarray, np.ndarray]:
    """1-mass open loop with both chamber pressures; basis [F_K1, V_M1, P_A, P_B]."""
    s = _symbols(p)
    m, b1, k1 = p.one_mass_total_mass, p.one_mass_load_damping, p.one_mass_load_stiffness
    d = -(s.Kpf * s.R + 1.0) / (s.R * s.C)
    a = np.array(
        [
            [0.0, k1, 0.0, 0.0],
            [-1 / m, -b1 / m, -s.AP / m, s.AP / m],
            [0.0, s.AP / s.C, d, 1 / (s.R * s.C)],
            [0.0, -s.AP / s.C, (-1 if printed else 1) / (s.R * s.C), -d if printed else d],
        ]
    )
    b = np.array([[0.0, 0.0], [1 / m, 0.0], [0.0, s.Kvf / s.C], [0.0, -s.Kvf / s.C]])
    return a, b


def test_erratum_04_eq_2_74_chamber_b_row():
    # Erratum 4: in 2.74 the P_B row must read [0, −A_P/C, +1/(RC), −(K_pf·R + 1)/(RC)]: the
    # leakage feeds B from A and the valve drains B. Proof: the Jacobian of swashlab's nonlinear
    # 1-mass model at null. Its √ΔP smoothing (100 Pa) changes slopes by ~1e-10: rtol 1e-8.
    p = P_SPRING
    system = nonlinear_model("1mass", "open")
    jac = system.linearize(null_state(system, p)).numeric(p)
    a, b = _si(jac)
    i = _index(jac)
    # thesis chamber A is compressed by +V: swashlab's chamber B (and vice versa); x_v flips.
    t = np.zeros((4, 4))
    t[0, i["x_p"]], t[1, i["v_p"]], t[2, i["P_B"]], t[3, i["P_A"]] = K1, 1.0, 1.0, 1.0
    a_th = t @ a @ np.linalg.inv(t)
    b_th = (t @ b)[:, [1, 0]] * np.array([1.0, -1.0])
    corrected, b_corr = _eq_2_74(p, printed=False)
    printed, _ = _eq_2_74(p, printed=True)
    _assert_same_matrix(a_th, corrected, [K1 * 1e-2, 0.1, 1e7, 1e7], rtol=1e-8)
    np.testing.assert_allclose(b_th, b_corr, rtol=1e-8, atol=0.0)
    assert _differing_entries(printed, corrected) == [(4, 3), (4, 4)]
    assert printed[3, 3] > 0 > corrected[3, 3]
    assert _max_real(printed) == pytest.approx(0.119, abs=1e-3)  # a growing pressure mode
    assert _max_real(corrected) < 0
    # 2.72/2.73 put −K_vfa·x_v into Ṗ_A and +K_vfb·x_v into Ṗ_B: opposite to 2.74's input
    # column (kept here) and to the closed loop 2.83, which needs 2.74's sign (erratum 6).
    assert b_corr[2, 1] > 0 > b_corr[3, 1]


def _eq_2_79(p: PlantParameters, printed: bool) -> np.ndarray:
    """1-mass open loop; basis [F_K1, V_M1, P_C]."""
    s = _symbols(p)
    m, b1, k1 = p.one_mass_total_mass, p.one_mass_load_damping, p.one_mass_load_stiffness
    return np.array(
        [
            [0.0, k1, 0.0],
            [-1.0 if printed else -1 / m, -b1 / m, -s.AP / m],
            [
                0.0,
                2 * s.AP / s.C,
                (2 - s.Kpf * s.R) / (s.R * s.C) if printed else -(2 + s.Kpf * s.R) / (s.R * s.C),
            ],
        ]
    )


def _one_mass_t() -> np.ndarray:
    """swashlab [x_p, v_p, P_L] -> thesis [F_K1, V_M1, P_C] (P_C = −P_L)."""
    return np.diag([K1, 1.0, -1.0])


def test_erratum_05a_eqs_2_78_2_79_one_mass_open_loop():
    # Erratum 5a: 2.79 needs A(2,1) = −1/M_1 and A(3,3) = −(2 + K_pf·R)/(RC); the printed
    # (2 − K_pf·R)/(RC) > 0 turns leakage into an energy source and the pressure mode grows.
    p = P_SPRING
    ss = linear_model("1mass", "open").numeric(p)
    assert [s.name for s in ss.states] == ["x_p", "v_p", "P_L"]
    a, b = _si(ss)
    t = _one_mass_t()
    corrected, printed = _eq_2_79(p, printed=False), _eq_2_79(p, printed=True)
    _assert_same_matrix(t @ a @ np.linalg.inv(t), corrected, [K1 * 1e-2, 0.1, 1e7])
    s = _symbols(p)
    # x_v column: +2K_vf/C in the thesis's x_v (= −swashlab x_v).
    assert -(t @ b)[2, 0] == pytest.approx(2 * s.Kvf / s.C, rel=MATRIX_RTOL)
    assert _differing_entries(printed, corrected) == [(2, 1), (3, 3)]
    assert printed[2, 2] == pytest.approx((2 - 0.8667) / (s.R * s.C), rel=1e-3)
    assert printed[2, 2] > 0
    stored = np.array([1 / K1, p.one_mass_total_mass, s.C / 2])  # spring, mass, 2 chambers
    assert _energy_rate_bound(corrected, stored) <= 1e-12 * np.abs(corrected).max()
    assert _energy_rate_bound(printed, stored) > 0.0
    assert _max_real(corrected) < 0 < _max_real(printed)
    printed_diag_only = corrected.copy()
    printed_diag_only[2, 2] = printed[2, 2]
    assert _max_real(printed_diag_only) > 0  # the diagonal alone already destabilises


def _eq_2_85(p: PlantParameters, printed: bool) -> tuple[np.ndarray, np.ndarray]:
    """1-mass closed loop; basis [F_K1, V_M1, P_C]; inputs [F_F, x_i]."""
    s = _symbols(p)
    m, k1 = p.one_mass_total_mass, p.one_mass_load_stiffness
    a = _eq_2_79(p, printed=False)
    a[2, 0] = -s.g * s.a * s.C / k1 if printed else s.g * s.a / k1  # printed: no 1/C, sign
    if printed:
        a[2, 2] = (2 - s.Kpf * s.R) / (s.R * s.C)
    b = np.array([[0.0, 0.0], [1 / m, 0.0], [0.0, (-1 if printed else 1) * s.g * s.b]])
    return a, b


def test_erratum_06_eqs_2_84_2_85_one_mass_closed_loop():
    # Erratum 6: 2.84 is the negative of the correct Ṗ_C; 2.85 mixes 2.84's signs (F_K1, x_i
    # entries, 2/R) with 2.79's +2A_P/C and drops the 1/C of the feedback entry. Corrected, it
    # is swashlab's closed loop; printed, the loop has positive feedback and is unstable.
    p = P_SPRING
    ss = linear_model("1mass", "closed").numeric(p)
    a, b = _si(ss)
    t = _one_mass_t()
    corrected, b_corr = _eq_2_85(p, printed=False)
    printed, b_printed = _eq_2_85(p, printed=True)
    _assert_same_matrix(t @ a @ np.linalg.inv(t), corrected, [K1 * 1e-2, 0.1, 1e7])
    b_th = (t @ b)[:, [1, 0]]  # swashlab inputs [x_i, F_ext, x_v_aux] -> thesis [F_F, x_i]
    np.testing.assert_allclose(b_th, b_corr, rtol=MATRIX_RTOL, atol=0.0)
    assert _differing_entries(printed, corrected) == [(3, 1), (3, 3)]
    assert _differing_entries(b_printed, b_corr) == [(3, 2)]
    s = _symbols(p)
    assert printed[2, 0] / corrected[2, 0] == pytest.approx(-s.C, rel=1e-12)  # 1/C missing
    # Consequences: corrected poles stable with the velocity-gain pole near −K_v; printed
    # unstable, and still unstable (+39 1/s, positive feedback) once the 1/C is restored.
    assert _max_real(corrected) == pytest.approx(-38.69, abs=0.01)  # the hydraulic pair
    ev = np.linalg.eigvals(corrected)
    assert ev[np.abs(ev.imag) < 1e-9].real[0] == pytest.approx(-39.99, abs=0.01)
    assert _max_real(printed) > 0
    sign_only = corrected.copy()
    sign_only[2, 0] = -corrected[2, 0]
    assert _max_real(sign_only) == pytest.approx(38.86, abs=0.01)
    # DC gain x_p/x_i = F_K1/(K_1·x_i): −b/a less the K_1 and leakage droop (0.04 %).
    c = np.array([1 / K1, 0.0, 0.0])
    assert _dc(corrected, b_corr, c)[1] == pytest.approx(-1.4994, abs=1e-4)
    assert ss.dc_gain()[0, 0] == pytest.approx(_dc(corrected, b_corr, c)[1], rel=1e-9)


def _appendix_b(p: PlantParameters, printed: bool) -> tuple[np.ndarray, np.ndarray]:
    """2-mass closed loop; basis [F_KR, V_R, V_Pt, P_C, X_P]; inputs [F_F, x_i]."""
    s = _symbols(p)
    mp, mr, kr, br = p.piston_mass, p.rotor_mass, p.rotor_stiffness, p.rotor_damping
    diag = (2 - s.R * s.Kpf) / (s.R * s.C) if printed else -(2 + s.R * s.Kpf) / (s.R * s.C)
    a = np.array(
        [
            [0.0, kr, -kr, 0.0, 0.0],
            [-1 / mr, -br / mr, br / mr, 0.0, 0.0],
            [1 / mp, br / mp, -br / mp, -s.AP / mp, 0.0],
            [0.0, 0.0, 2 * s.AP / s.C, diag, s.g * s.a],
            [0.0, 0.0, 1.0, 0.0, 0.0],
        ]
    )
    b = np.zeros((5, 2))
    b[1, 0] = 1 / mr
    b[3, 1] = (-1 if printed else 1) * s.g * s.b
    return a, b


def test_erratum_05b_appendix_b_two_mass_signs():
    # Erratum 5b: appendix B's A(4,4) must be −(2 + R·K_pf)/(RC) and B's x_i entry +2K_vf·K_ls·b/
    # (C(a+b)), same sign as the X_P feedback (eq. 2.83). Printed, x_p/x_i = +b/a, against the
    # thesis's −1 cm -> +1.5 cm, and the leakage makes energy.
    p = P_NO_SEAL
    ss = linear_model("2mass", "closed").numeric(p)
    a, b = _si(ss)
    i = _index(ss)
    kr = p.rotor_stiffness
    t = np.zeros((5, 5))
    t[0, i["x_R"]], t[0, i["x_p"]] = kr, -kr
    t[1, i["v_R"]], t[2, i["v_p"]], t[3, i["P_L"]], t[4, i["x_p"]] = 1.0, 1.0, -1.0, 1.0
    corrected, b_corr = _appendix_b(p, printed=False)
    printed, b_printed = _appendix_b(p, printed=True)
    _assert_same_matrix(t @ a @ np.linalg.inv(t), corrected, [kr * 1e-2, 0.1, 0.1, 1e7, 1e-2])
    np.testing.assert_allclose((t @ b)[:, [1, 0]], b_corr, rtol=MATRIX_RTOL, atol=0.0)
    assert _differing_entries(printed, corrected) == [(4, 4)]
    assert _differing_entries(b_printed, b_corr) == [(4, 2)]
    c = np.zeros(5)
    c[4] = 1.0
    assert _dc(corrected, b_corr, c)[1] == pytest.approx(-1.5, rel=1e-6)  # leakage droop 4e-9
    assert _dc(printed, b_printed, c)[1] == pytest.approx(+1.5, rel=1e-6)
    s = _symbols(p)
    stored = np.array([1 / kr, p.rotor_mass, p.piston_mass, s.C / 2])  # open-loop 4x4 block
    assert _energy_rate_bound(corrected[:4, :4], stored) <= 1e-12 * np.abs(corrected).max()
    assert _energy_rate_bound(printed[:4, :4], stored) > 0.0


def _eq_2_121(p: PlantParameters, printed: bool) -> np.ndarray:
    """3-mass open loop; basis [F_KB, F_KS, V_B, V_S, V_Pt, P_C]."""
    s = _symbols(p)
    mp, ms, mb = p.piston_mass, p.swashplate_mass, p.blade_mass
    ks, bs, kb, bb = (
        p.swashplate_stiffness,
        p.swashplate_damping,
        p.blade_stiffness,
        p.blade_damping,
    )
    return np.array(
        [
            [0.0, 0.0, kb, -kb, 0.0, 0.0],
            [0.0, 0.0, 0.0, ks, -ks, 0.0],
            [-1 / mb, 0.0, -bb / mb, bb / mb, 0.0, 0.0],
            [0.0 if printed else 1 / ms, -1 / ms, bb / ms, (-bb - bs) / ms, bs / ms, 0.0],
            [0.0, 1 / mp, 0.0, bs / mp, -bs / mp, s.AP / mp],
            [
                0.0,
                0.0,
                0.0,
                0.0,
                (2 if printed else -2) * s.AP / s.C,
                (2 - s.R * s.Kpf) / (s.R * s.C) if printed else -(2 + s.R * s.Kpf) / (s.R * s.C),
            ],
        ]
    )


def _three_mass_t(ss, p: PlantParameters, with_xp: bool) -> np.ndarray:
    """swashlab [x_p, v_p, x_S, v_S, x_B, v_B, P_L] -> thesis [F_KB, F_KS, V_B, V_S, V_Pt, P_C
    (, X_Pt)]; without X_Pt it drops the rigid-body translation (kernel of T)."""
    i = _index(ss)
    kb, ks = p.blade_stiffness, p.swashplate_stiffness
    t = np.zeros((7 if with_xp else 6, 7))
    t[0, i["x_B"]], t[0, i["x_S"]] = kb, -kb
    t[1, i["x_S"]], t[1, i["x_p"]] = ks, -ks
    t[2, i["v_B"]], t[3, i["v_S"]], t[4, i["v_p"]], t[5, i["P_L"]] = 1.0, 1.0, 1.0, 1.0
    if with_xp:
        t[6, i["x_p"]] = 1.0
    return t


def test_erratum_07_eq_2_121_three_mass_open_loop():
    # Erratum 7: 2.121 needs A(4,1) = +1/M_S (F_KB pulls the swashplate, 2.117), A(6,5) = −2A_P/C
    # (with +A_P/M_Pt in row 5, extension expands the pressurised chamber) and A(6,6) =
    # −(2 + R·K_pf)/(RC). Printed: momentum is not conserved and the hydraulic spring is negative.
    p = P_NO_SEAL
    ss = linear_model("3mass", "open").numeric(p)
    a, b = _si(ss)
    t = _three_mass_t(ss, p, with_xp=False)
    corrected, printed = _eq_2_121(p, printed=False), _eq_2_121(p, printed=True)
    translation = np.zeros(7)
    for name in ("x_p", "x_S", "x_B"):
        translation[_index(ss)[name]] = 1.0
    # rigid translation: kernel of T and mapped to 0 by A (no spring to ground), up to rounding
    assert np.all(np.abs(a @ translation) <= 1e-14 * (np.abs(a) @ translation))
    magnitudes = [p.blade_stiffness * 1e-2, p.swashplate_stiffness * 1e-2, 0.1, 0.1, 0.1, 1e7]
    _assert_same_matrix(t @ a @ np.linalg.pinv(t), corrected, magnitudes)
    s = _symbols(p)
    assert (t @ b)[5, 0] == pytest.approx(2 * s.Kvf / s.C, rel=MATRIX_RTOL)  # +2K_vf/C·x_v
    assert _differing_entries(printed, corrected) == [(4, 1), (6, 5), (6, 6)]
    # Momentum: Σ M·V̇ = F_F + A_P·P_C (internal forces cancel) only with the correction.
    m = np.array([0.0, 0.0, p.blade_mass, p.swashplate_mass, p.piston_mass, 0.0])
    external = np.zeros(6)
    external[5] = s.AP
    np.testing.assert_allclose(m @ corrected, external, atol=1e-12)
    np.testing.assert_allclose(m @ printed - external, [-1, 0, 0, 0, 0, 0], atol=1e-12)
    stored = np.array(
        [
            1 / p.blade_stiffness,
            1 / p.swashplate_stiffness,
            p.blade_mass,
            p.swashplate_mass,
            p.piston_mass,
            s.C / 2,
        ]
    )
    assert _energy_rate_bound(corrected, stored) <= 1e-12 * np.abs(corrected).max()
    assert _energy_rate_bound(printed, stored) > 1e3
    # printed: a real pole near +sqrt(2·A_P²/(M_P·C)) ≈ +2.1e3 1/s (negative hydraulic spring)
    assert _max_real(printed) == pytest.approx(2099.0, rel=1e-3)
    assert _max_real(corrected) < 0


def _eq_2_127(p: PlantParameters, printed: bool) -> tuple[np.ndarray, np.ndarray]:
    """3-mass closed loop; basis [F_KB, F_KS, V_B, V_S, V_Pt, P_C, X_Pt]; inputs [F_F, x_i]."""
    s = _symbols(p)
    a = np.zeros((7, 7))
    a[:6, :6] = _eq_2_121(p, printed=printed)
    if printed:
        a[4, 1] = -1 / p.piston_mass  # −1/M_P against 2.121's +1/M_Pt
        a[5, 5] = -(2 - s.R * s.Kpf) / (s.R * s.C)
    a[5, 6] = -s.g * s.a
    a[6, 4] = 1.0
    b = np.zeros((7, 2))
    b[2, 0] = 1 / p.blade_mass
    b[5, 1] = -s.g * s.b
    return a, b


def test_erratum_08_eqs_2_125_2_129_three_mass_closed_loop():
    # Erratum 8: the state matrix (labelled B^T) repeats 2.121's A(4,1) and P_C-row slips, flips
    # A(5,2) to −1/M_P and gives A(6,6) = −(2 − R·K_pf)/(RC); 2.125 adds a constant −K_pf·P_S.
    p = P_NO_SEAL
    ss = linear_model("3mass", "closed").numeric(p)
    a, b = _si(ss)
    t = _three_mass_t(ss, p, with_xp=True)
    corrected, b_corr = _eq_2_127(p, printed=False)
    printed, _ = _eq_2_127(p, printed=True)
    magnitudes = [p.blade_stiffness * 1e-2, p.swashplate_stiffness * 1e-2, 0.1, 0.1, 0.1, 1e7, 1e-2]
    _assert_same_matrix(t @ a @ np.linalg.inv(t), corrected, magnitudes)
    np.testing.assert_allclose((t @ b)[:, [1, 0]], b_corr, rtol=MATRIX_RTOL, atol=0.0)
    assert _differing_entries(printed, corrected) == [(4, 1), (5, 2), (6, 5), (6, 6)]
    # 2.129 prints the x_i row of B^T with 6 entries, the coefficient 5th (V_Pt); it is the 6th
    # (P_C) of 7 states, the state 2.125's text calls the "8th".
    assert corrected.shape == (7, 7) and np.flatnonzero(b_corr[:, 1]).tolist() == [5]
    assert _max_real(corrected) < 0
    assert _max_real(printed) == pytest.approx(2183.0, rel=1e-3)  # two unstable real poles
    assert int((np.linalg.eigvals(printed).real > 0).sum()) == 2
    c = np.zeros(7)
    c[6] = 1.0
    assert _dc(corrected, b_corr, c)[1] == pytest.approx(-1.5, rel=1e-6)
    # 2.125's −K_pf·P_S/C is a constant input: at rest (x_i = F_F = 0) the piston would sit at
    # X_P = −K_pf·P_S·(a+b)/(2·K_vf·K_ls·a) instead of 0.
    s = _symbols(p)
    forcing = np.zeros(7)
    forcing[5] = -s.Kpf * p.supply_pressure / s.C
    rest = np.linalg.solve(corrected, -forcing)
    offset = -s.Kpf * p.supply_pressure * (s.a + s.b) / (2 * s.Kvf * s.Kls * s.a)
    assert rest[6] == pytest.approx(offset, rel=1e-9)
    assert offset == pytest.approx(-17.1e-6, rel=1e-2)  # m, with swashlab's null K_pf


# --------------------------------------------------------------------------------------------
# Erratum 9: linear-graph counts (eqs. 2.45-2.48, tables 2.1, 2.4, appendix B)


def test_erratum_09_eqs_2_45_2_48_linear_graph_counts():
    # Erratum 9: with the tabulated tree size N − N_D the formulas 2.47/2.48 do not give the
    # equations actually written; a tree of N − 2 branches (the mechanical and hydraulic
    # subgraphs, joined by the piston) with S_T = 2 does, for all three models.
    graphs = {
        # name: (B, N, S_A, S_T, tabulated N − N_D, elemental, continuity, compatibility listed)
        "1-mass, table 2.1": (12, 5, 0, 2, 4, 10, 3, 7),
        "3-mass, table 2.4": (16, 7, 0, 2, 6, 14, 5, 9),
        "2-mass, appendix B with N = 6": (13, 6, 0, 2, 5, 11, 4, 7),
    }
    for name, (b, n, sa, st, tree_tab, elem, cont, comp) in graphs.items():
        s = sa + st
        assert 2 * (b - s) == elem + cont + comp, name  # eq. 2.45: unknowns = equations
        assert b - s == elem, name  # eq. 2.46
        assert (tree_tab - sa, b - tree_tab - st) == (cont + 1, comp - 1), name  # table: wrong
        tree = n - 2
        assert (tree - sa, b - tree - st) == (cont, comp), name  # N − 2 branches: right
    # 2.48 prints 12 − 4 − 1 = 7: tree 4 (table 2.1) and S_T = 1 (table: 2), two slips cancel.
    b, tree_printed, st_printed = 12, 4, 1
    assert b - tree_printed - st_printed == b - (5 - 2) - 2 == 7
    # Appendix B prints N = 7; with N − 2 = 5 tree branches its own 4 continuity and 7
    # compatibility equations (the text says "8 and 7") cannot come out.
    assert (7 - 2 - 0, 13 - (7 - 2) - 2) == (5, 6) != (4, 7)


# --------------------------------------------------------------------------------------------
# Errata 10-12: chapter 4


def test_erratum_10_eq_4_3_servo_damping_ratio():
    # Erratum 10: (1/340)²s² + (14/340)s + 1 has ω_n = 340 rad/s and ζ = 7 (two real poles,
    # −24.5 and −4736 rad/s: a 3.9 Hz lag); 1.4/340 would give ζ = 0.7 and a 55 Hz servo.
    wn = 340.0
    for numerator, zeta in ((14.0, 7.0), (1.4, 0.7)):
        assert numerator / wn * wn / 2 == pytest.approx(zeta, rel=1e-12)
    poles = np.sort(np.roots([1 / wn**2, 14 / wn, 1.0]).real)
    np.testing.assert_allclose(
        poles, [-wn * (7 + math.sqrt(48)), -wn * (7 - math.sqrt(48))], rtol=1e-12
    )
    np.testing.assert_allclose(poles, [-4735.59, -24.411], rtol=1e-4)
    intended = np.roots([1 / wn**2, 1.4 / wn, 1.0])
    np.testing.assert_allclose(np.abs(intended), wn, rtol=1e-12)
    np.testing.assert_allclose(-intended.real / np.abs(intended), 0.7, rtol=1e-12)

    def bandwidth_hz(zeta):  # |G(jω)| = 1/√2 for 1/((s/ωn)² + 2ζ s/ωn + 1), closed form
        k = 4 * zeta**2 - 2
        return wn * math.sqrt((-k + math.sqrt(k * k + 4)) / 2) / (2 * math.pi)

    for zeta, f_expected in ((7.0, 3.885), (0.7, 54.66)):
        f = bandwidth_hz(zeta)
        s = 2j * math.pi * f
        assert abs(1 / ((s / wn) ** 2 + 2 * zeta * s / wn + 1)) == pytest.approx(2**-0.5, rel=1e-9)
        assert f == pytest.approx(f_expected, rel=1e-3)


def test_erratum_11_table_4_1_strategy_3_ratio_is_documented():
    # Erratum 11: table 4.1 lists no ratio for "Strategy 3"; the doc and the shipped strategy
    # table (swashlab.design.loop.strategies) both use the assumed value f2/f1 = 3.
    from swashlab.design.loop.strategies import FEEDBACK_RATIOS

    text = ERRATA_DOC.read_text(encoding="utf-8")
    assert "Strategy 3: assumed f2/f1 = 3" in text
    strategy_3 = [ratio for name, ratio in FEEDBACK_RATIOS.items() if name.startswith("strategy 3")]
    assert strategy_3 == [3.0]
    # With f2/f1 = 3 the summer (eq. 4.19) weights the rotor 3:1, i.e. 75 % of the feedback.
    f1, f2 = 1.0, 3.0
    assert f2 / (f1 + f2) == 0.75


def test_note_table_4_1_assumed_strategy_3_with_default_calibration():
    # Note to erratum 11 (calibration-dependent, not an erratum): with swashlab's defaults and an
    # ideal feedback actuator, rotor feedback f2/f1 = 3 destabilises the rotor mode; 0.33 and 1
    # do not. x_fb = (x_p + r·x_R)/(1 + r) enters as x_v_aux = −K_ls·a/(a+b)·(x_fb − x_p).
    ss = linear_model("2mass", "closed").numeric(P)
    a, b = _si(ss)
    i, j = _index(ss), [s.name for s in ss.inputs].index("x_v_aux")
    gain = P.layshaft_ratio * P.lever_a / (P.lever_a + P.lever_b)
    growth = {}
    for r in (0.0, 0.33, 1.0, 3.0):
        k = np.zeros(a.shape[0])
        k[i["x_R"]], k[i["x_p"]] = -gain * r / (1 + r), gain * r / (1 + r)
        growth[r] = _max_real(a + np.outer(b[:, j], k))
    assert growth[0.0] < growth[0.33] < growth[1.0] < 0 < growth[3.0]
    assert growth[3.0] == pytest.approx(2.10, abs=0.01)  # 1/s


def test_erratum_12_eq_4_16_counts_the_mechanical_path_twice():
    # Erratum 12: 4.16's "x_v,SCA = K_ls((K_P + 1)e + …)" is the *total* valve input: the "+1" is
    # the mechanical path K_ls·e, which the layshaft already carries. Used as the SCA term of
    # 4.15 it doubles the mechanical loop: x_v = K_ls(K_P + 2)e.
    ss = linear_model("1mass", "closed").numeric(P)
    a, b = _si(ss)
    i, j = _index(ss)["x_p"], [s.name for s in ss.inputs].index("x_v_aux")
    kls, lever = P.layshaft_ratio, P.lever_a / (P.lever_a + P.lever_b)

    def with_sca(k_aux):  # x_v_aux = k_aux·e, e = −a/(a+b)·x_p the layshaft's input (x_i = 0)
        k = np.zeros(a.shape[0])
        k[i] = -lever * k_aux
        return a + np.outer(b[:, j], k)

    def with_layshaft(ratio):
        return _si(linear_model("1mass", "closed").numeric(P.replace(layshaft_ratio=ratio)))[0]

    for kp in (0.0, 0.5):
        d = [1e-2, 0.1, 1e7]
        _assert_same_matrix(with_sca(kls * (kp + 1)), with_layshaft(kls * (kp + 2)), d)  # 4.16
        _assert_same_matrix(with_sca(kls * kp), with_layshaft(kls * (kp + 1)), d)  # intended

    # With zero SCA gains the "SCA" of 4.16 already doubles the velocity gain K_v (the real
    # closed-loop pole sits near −K_v·(1 − small hydraulic correction)).
    def real_pole(m):
        ev = np.linalg.eigvals(m)
        return float(ev[np.abs(ev.imag) < 1e-6].real.max())

    assert real_pole(a) == pytest.approx(-P.velocity_gain, rel=0.01)
    assert real_pole(with_sca(kls)) == pytest.approx(-2 * P.velocity_gain, rel=0.03)


# --------------------------------------------------------------------------------------------
# Errata 13-14: bench frequencies and nomenclature


def test_erratum_13_bench_test_frequencies():
    # Erratum 13: the sine tests ran 0.217-6.944 Hz (table 3.8, 3.1.4.2.x, 3.1.5), not 0.25-4 Hz
    # (3.1.3.2) nor 0.29-9.2 Hz (3.1.4.2); the top test exceeds the PIA's 4 Hz rating (3.1.2.3).
    f = sorted(t.frequency_hz for t in BENCH_SINE_TESTS.values())
    assert (f[0], f[-1]) == (0.217, 6.944)
    assert (f[0], f[-1]) != (0.25, 4.0) and (f[0], f[-1]) != (0.29, 9.2)
    # the set is 0.217·2^k, k = 0, 1, 2, 4, 5 (to the printed 3 decimals)
    np.testing.assert_allclose(f, [0.217 * 2**k for k in (0, 1, 2, 4, 5)], atol=5e-4)
    assert f[-1] > 4.0


def test_erratum_14_nomenclature_kb_is_blade_stiffness_bs_swashplate_damping():
    # Erratum 14: the list of symbols calls K_B the swashplate stiffness and B_S the blade
    # damping; in 2.114-2.117 K_B, B_B join swashplate and blades and K_S, B_S piston and
    # swashplate. Doubling K_B lifts the blade mode by √2, doubling B_S damps the swashplate mode.
    def modes(p):
        ev = np.linalg.eigvals(_si(linear_model("3mass", "open").numeric(p))[0])
        ev = ev[ev.imag > 0]
        ev = ev[np.argsort(np.abs(ev))]
        return np.abs(ev) / (2 * math.pi), -ev.real / np.abs(ev)

    f0, z0 = modes(P)
    assert f0[0] == pytest.approx(2.39, abs=0.01) and f0[1] == pytest.approx(39.2, abs=0.1)
    f_kb, _ = modes(P.replace(blade_stiffness=2 * P.blade_stiffness))
    assert f_kb[0] / f0[0] == pytest.approx(math.sqrt(2), rel=0.01)  # blade mode: K_B
    assert f_kb[1] / f0[1] == pytest.approx(1.0, abs=0.01)  # swashplate mode: not K_B
    _, z_bs = modes(P.replace(swashplate_damping=2 * P.swashplate_damping))
    assert z_bs[1] / z0[1] > 1.5  # swashplate mode: B_S
    assert z_bs[0] / z0[0] == pytest.approx(1.0, abs=1e-3)  # blade mode: not B_S


# --------------------------------------------------------------------------------------------
# Errata 16-21: found while checking the above


def test_erratum_16_eqs_2_141_2_142_feedback_sign():
    # Erratum 16: e = D − D_ref with x_v = K_ls·e is positive feedback when x_v > 0 extends
    # (2.5.2.1: P_A > P_B, V_A = A_A(x_t + x_p)); e = D_ref − D and the lever factor a/(a+b)
    # give swashlab's closed loop exactly (D_ref = −(b/a)·x_i).
    ss_open = linear_model("1mass", "open").numeric(P)
    a, b = _si(ss_open)
    i = _index(ss_open)["x_p"]
    kls, lever = P.layshaft_ratio, P.lever_a / (P.lever_a + P.lever_b)
    row = np.zeros(a.shape[0])
    row[i] = 1.0
    printed = a + np.outer(b[:, 0], kls * row)  # x_v = +K_ls·(x_p − D_ref)
    corrected = a + np.outer(b[:, 0], -kls * lever * row)
    closed_a, closed_b = _si(linear_model("1mass", "closed").numeric(P))
    _assert_same_matrix(corrected, closed_a, [1e-2, 0.1, 1e7])
    d_ref_per_xi = -P.lever_b / P.lever_a
    np.testing.assert_allclose(
        b[:, 0] * kls * lever * d_ref_per_xi, closed_b[:, 0], rtol=MATRIX_RTOL, atol=0.0
    )
    assert _max_real(corrected) < 0
    # printed: the servo runs away, a little slower than the rigid-piston estimate K_ls·K_q/A_P
    # (oil compliance and leakage take 6 % off it)
    runaway = kls * P.flow_gain / P.piston_area
    assert 0.9 * runaway < _max_real(printed) < runaway


def test_erratum_17_eqs_2_143_2_146_valve_edges():
    # Erratum 17: for x_v < 0 the printed opening "x_v + x_0" shrinks the open edges by x_0
    # (|x_v| − x_0) where x_v ≥ 0 enlarges them (x_v + x_0); with x_0 only on the x_v ≥ 0 pair
    # the centred valve passes net load flow; |P_S − P_A| under the root forbids reverse flow.
    x0, xv = P.valve_null_opening, 0.5e-3

    def printed_opening(x):  # magnitude of the open pair's opening in 2.143-2.146
        return abs(x + x0)

    assert printed_opening(+xv) - printed_opening(-xv) == pytest.approx(2 * x0, rel=1e-9)
    # centred valve, P_A = P_B = P_0: only P->A and B->T leak (x_v >= 0 branch)
    q_load_null = CD * W * x0 * math.sqrt(2 * (PS - P0) / RHO)
    assert q_load_null == pytest.approx(P.flow_gain * x0, rel=1e-12)
    assert q_load_null / P.piston_area == pytest.approx(0.678e-3, rel=1e-3)  # m/s creep
    # swashlab's four symmetric edges cancel at null (its null is an equilibrium)
    system = nonlinear_model("1mass", "open")
    f, _ = system.functions()
    assert np.abs(np.array(f(null_state(system, P), [0.0, 0.0], P.vector()))).max() < 1e-12
    # reverse flow: P_A 1 MPa above supply still fills A through |P_S − P_A|
    p_a = PS + 1e6
    printed_flow = CD * W * xv * math.sqrt(2 * abs(PS - p_a) / RHO)
    physical = float(hyd.orifice_flow(xv, PS - p_a, CD, W, RHO))
    assert printed_flow > 0 > physical
    assert physical == pytest.approx(-printed_flow, rel=1e-8)


def test_erratum_18_eq_4_13_linkage_ratio_inverted():
    # Erratum 18: the steady state of 4.18 (x_v,1 = 0, x_i = x_stab = 0) gives
    # |x_SCA/x_p| = a/(a+b)·d/(c+d)·e/f; 4.13 prints f/e. Same value only for e = f (thesis 4.3).
    def ratios(a, b, c, d, e, f):
        pilot = d * e / ((c + d) * (e + f)) * a / (a + b)  # x_v,1 per x_p, eq. 4.18
        sca = f / (e + f)  # x_v,1 per x_SCA, eqs. 4.12 and 4.17
        x_sca_per_xp = -pilot / sca  # x_v,1 = 0
        printed = a / (a + b) * d / (c + d) * f / e
        corrected = a / (a + b) * d / (c + d) * e / f
        return x_sca_per_xp, printed, corrected

    solved, printed, corrected = ratios(1.0, 1.5, 1.0, 2.0, 1.0, 3.0)
    assert abs(solved) == pytest.approx(corrected, rel=1e-12)
    assert printed / abs(solved) == pytest.approx(9.0, rel=1e-12)  # (f/e)²
    solved, printed, corrected = ratios(1.0, 1.5, 1.0, 1.0, 1.0, 1.0)  # c = d, e = f
    assert abs(solved) == pytest.approx(printed, rel=1e-12) == pytest.approx(corrected)
    # the same steady state with the stability actuator confirms 4.4 (no erratum there)
    a, b, c, d = 1.0, 1.5, 1.0, 2.0
    assert (d * a / (a + b)) / c == pytest.approx(a / (a + b) * d / c, rel=1e-12)


def test_erratum_19_eq_3_3_pitch_formula():
    # Erratum 19: 3.3 prints arctan((D1 + D2)/(a√3)); with D = (−30, +15, +15) mm the
    # numerator giving its 45 mm is D2 − D1, and "a" is s/2 = 300 mm (a√3 = the plate height).
    d = fca_inputs_to_displacements(BENCH_STEP_TESTS["FWD_CYC"]) * 1e3  # mm
    np.testing.assert_allclose(d, [-30.0, 15.0, 15.0], atol=1e-9)
    height = 300.0 * math.sqrt(3)
    assert height == pytest.approx(DEFAULT_GEOMETRY.height * 1e3, rel=1e-12)
    assert math.degrees(math.atan((d[0] + d[1]) / height)) == pytest.approx(-1.65, abs=0.005)
    assert math.degrees(math.atan((d[1] - d[0]) / height)) == pytest.approx(4.95, abs=0.005)
    # swashlab's exact asin form (kinematics module) is 0.018° above the arctan value
    assert swashplate_attitude(d * 1e-3).pitch_deg == pytest.approx(4.968, abs=0.001)


def test_erratum_20_section_2_4_1_high_capacitance_is_slower():
    # Erratum 20: 2.4.1 says oil of high capacitance is preferred for rapid response; the
    # hydraulic mode ω_h² = 2A_P²/(C·M) (Merritt 4β A_P²/(V_t M)) falls as C = V_0/β rises.
    m = P.one_mass_total_mass
    s = _symbols(P)
    omega = math.sqrt(2 * s.AP**2 / (s.C * m))
    assert omega / (2 * math.pi) == pytest.approx(P.hydraulic_natural_frequency_hz(m), rel=1e-12)
    assert P.hydraulic_natural_frequency_hz(m) == pytest.approx(91.0, rel=1e-9)
    softer = P.replace(bulk_modulus=P.bulk_modulus / 2)  # capacitance doubled
    ratio = softer.hydraulic_natural_frequency_hz(m) / P.hydraulic_natural_frequency_hz(m)
    assert ratio == pytest.approx(1 / math.sqrt(2), rel=1e-12)


def test_erratum_21_transfer_function_counts():
    # Erratum 21: 2.2.3 counts 3 inputs and 3 transfer functions, 2.2.5 counts 9; the input
    # matrices of 2.79 (F_F, x_v) and 2.85 (F_F, x_i) have 3 states x 2 inputs: 6 each.
    s = _symbols(P_SPRING)
    b_2_79 = np.array([[0.0, 0.0], [1 / P_SPRING.one_mass_total_mass, 0.0], [0.0, 2 * s.Kvf / s.C]])
    _, b_2_85 = _eq_2_85(P_SPRING, printed=False)
    for b in (b_2_79, b_2_85):
        assert b.shape == (3, 2) and b.size == 6
        assert np.count_nonzero(b) == 2  # each input drives one state equation directly
    # swashlab's open loop has the same two inputs; its closed loop adds x_v_aux (not in 2.85)
    assert [u.name for u in linear_model("1mass", "open").inputs] == ["x_v", "F_ext"]
    assert [u.name for u in linear_model("1mass", "closed").inputs] == ["x_i", "F_ext", "x_v_aux"]


def test_erratum_22_eq_3_1_step_input():
    # Erratum 22: eq. 3.1 as printed swings ±A/2 around zero; the bench steps go 0 -> A.
    from swashlab.models.runs import Waveform

    a_step, t_d = 0.02, 0.3
    t = np.array([0.0, t_d, 2.0])
    printed = a_step * np.tanh(24 * (t - t_d) + 1) / 2
    assert printed[0] == pytest.approx(-a_step / 2, rel=1e-5)
    assert printed[1] == pytest.approx(a_step * np.tanh(1.0) / 2)
    corrected = Waveform(step=a_step, step_time=t_d)(t)
    # at t = 0 the corrected form is still (tanh(-7.2) + 1)/2 = 5.6e-7 of A_step above 0
    assert corrected == pytest.approx([0.0, a_step / 2, a_step], abs=2e-8)
