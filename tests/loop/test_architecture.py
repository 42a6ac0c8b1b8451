"""The controlled FCA (thesis chapter 4) against the plant and closed-form physics."""

import casadi as ca
import numpy as np
import pytest

from swashlab.design.loop.architecture import controlled_linear_model, controlled_system
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import linear_model, thesis
from swashlab.models.simulation import null_state

P = thesis()
Q = ControllerParameters.default()
F_HZ = np.logspace(-1, 2.5, 80)


def _ss(kind, structure, q=Q, p=P, **kw):
    return controlled_linear_model(kind, structure, **kw).numeric(p, q.vector())


def _stable(ss):
    return bool(np.max(ss.poles().real) < 0)


def test_without_control_blocks_it_is_the_mechanical_fca():
    ours = _ss("3mass", ControllerStructure())
    plant = linear_model("3mass").numeric(P)
    g1 = ours.frequency_response(F_HZ)[:, :2]
    g0 = plant.frequency_response(F_HZ)[: g1.shape[0], :2]
    assert np.max(np.abs(g1 - g0)) < 1e-12 * np.max(np.abs(g0))


@pytest.mark.parametrize("law", ["P", "PI", "PID"])
def test_sca_keeps_the_lever_steady_state(law):
    # At DC the SCA error vanishes for any law with a nonzero gain, so x_p/x_i stays -b/a.
    q = Q.replace(sca_kp=0.8, sca_ki=4.0, sca_kd=0.01)
    ss = _ss("2mass", ControllerStructure(sca=law), q)
    assert _stable(ss)
    assert ss.dc_gain()[0, 0] == pytest.approx(-1.5, rel=1e-9)


def test_literal_servo_has_the_thesis_poles():
    # eq. 4.3 as printed: s²/340² + (14/340)s + 1 -> poles -24.5 and -4735.5 rad/s (zeta = 7).
    ss = _ss("2mass", ControllerStructure(sca="P"))  # K_P = 0: the servo is an isolated block
    poles = np.sort(ss.poles().real)
    expected = np.sort(np.roots([1 / 340**2, 14 / 340, 1]).real)
    for pole in expected:
        assert np.min(np.abs(poles - pole)) < 1e-6 * abs(pole)


def _rotor_feedback_stable(f2_f1, layshaft=P.layshaft_ratio):
    p = P.replace(layshaft_ratio=layshaft)
    ss = _ss("2mass", ControllerStructure(feedback_actuator="ideal"), Q.replace(f2_f1=f2_f1), p)
    return _stable(ss)


def _bisect(stable_at, lo, hi, steps=50):
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable_at(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def _rigid_hydraulics_limit(k_v):
    """Routh on M s³ + (B + k M) s² + (K + K_v B) s + K_v K, k = K_v/(1 + r): r at the limit.

    2-mass, valve-controlled cylinder taken as a pure integrator (x_p' = −K_v·(x_fb + b/a x_i)),
    ideal feedback actuator; stable iff (B + k M)(K + K_v B) > M K_v K.
    """
    m, k, b = P.rotor_mass, P.rotor_stiffness, P.rotor_damping
    k_crit = m * k_v * k / (k + k_v * b) / m - b / m
    return k_v / k_crit - 1.0


def test_rotor_position_feedback_loses_stability_where_routh_says():
    # Feeding x_R back through the integrating valve removes damping from the rotor mode; the
    # closed form neglects the oil compliance (hydraulic mode 350 Hz vs rotor 2.4 Hz), so 5 %.
    predicted = _rigid_hydraulics_limit(P.velocity_gain)
    assert 1.0 < predicted < 3.0  # f2/f1 = 1 stable, f2/f1 = 3 unstable (the thesis's strategies)
    found = _bisect(_rotor_feedback_stable, 0.0, 10.0)
    assert found == pytest.approx(predicted, rel=0.05)
    assert _rotor_feedback_stable(1.0) and not _rotor_feedback_stable(3.0)


def test_pure_rotor_feedback_is_stable_only_for_small_velocity_gains():
    # r -> inf: B(K + K_v B) > M K_v K, i.e. K_v < B K / (M K - B²) ≈ 5 1/s here.
    m, k, b = P.rotor_mass, P.rotor_stiffness, P.rotor_damping
    k_v_limit = b * k / (m * k - b**2)
    layshaft_per_kv = P.layshaft_ratio / P.velocity_gain
    found = _bisect(lambda ls: _rotor_feedback_stable(1e6, ls), 1e-4, P.layshaft_ratio) / (
        layshaft_per_kv
    )
    assert found == pytest.approx(k_v_limit, rel=0.05)


def test_rotor_feedback_raises_the_rotor_peak():
    # The physics, not the thesis's claim: the rotor peak rises with f2/f1 (the damping term
    # B + k·M of the closed-loop polynomial shrinks as k = K_v/(1 + r) falls).
    f = np.linspace(0.5, 10, 20000)

    def peak_db(r):
        ss = _ss("2mass", ControllerStructure(feedback_actuator="ideal"), Q.replace(f2_f1=r))
        i = [s.name for s in ss.outputs].index("x_R")
        return 20 * np.log10(np.abs(ss.frequency_response(f)[i, 0]).max() / 1.5)

    peaks = [peak_db(r) for r in (0.0, 0.33, 1.0)]
    assert peaks[0] < peaks[1] < peaks[2], peaks


def test_broken_loop_closes_back_to_the_closed_loop():
    structure = ControllerStructure(sca="PI", feedback_actuator="servo")
    q = Q.replace(sca_kp=0.5, sca_ki=2.0, f2_f1=0.33)
    closed = _ss("3mass", structure, q)
    broken = _ss("3mass", structure, q, break_at_valve=True)
    names_in = [s.name for s in broken.inputs]
    names_out = [s.name for s in broken.outputs]
    a, b, c, d = broken.A, broken.B, broken.C, broken.D
    i_v, o_v = names_in.index("x_v_break"), names_out.index("x_v_cmd")
    # close x_v_break = x_v_cmd (no feedthrough from x_v_break to x_v_cmd)
    assert d[o_v, i_v] == 0
    a_cl = a + np.outer(b[:, i_v], c[o_v, :])
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(a_cl)), np.sort_complex(closed.poles()), rtol=1e-9
    )


def test_nonlinear_controlled_system_linearises_to_the_linear_one():
    structure = ControllerStructure(sca="PI", feedback_actuator="servo", pressure_feedback=True)
    q = Q.replace(sca_kp=0.5, sca_ki=2.0, f2_f1=0.33, pressure_feedback_gain=1e-10)
    nonlinear = controlled_system("3mass", structure, hydraulics="nonlinear")
    jac = nonlinear.linearize(null_state(nonlinear, P)).numeric(P, q.vector())
    lin = _ss("3mass", structure, q)
    g_j = jac.frequency_response(F_HZ)
    g_l = lin.frequency_response(F_HZ)
    for out in ("x_p", "x_R", "x_SCA", "Q_L"):
        oj = [s.name for s in jac.outputs].index(out)
        ol = [s.name for s in lin.outputs].index(out)
        err = np.abs(g_j[oj, 0] - g_l[ol, 0]).max() / np.abs(g_l[ol, 0]).max()
        assert err < 1e-8, (out, err)


def test_gains_are_symbolic_for_exact_derivatives():
    structure = ControllerStructure(sca="PI")
    model = controlled_linear_model("2mass", structure)
    p = ca.SX.sym("p", len(model.parameter_names))
    a, _, _, _ = model.abcd(p)
    k = model.parameter_names.index("sca_kp")
    assert ca.depends_on(a, p[k])
    assert ca.depends_on(a, p[model.parameter_names.index("layshaft_ratio")])


def test_unknown_structure_and_bad_gains_are_rejected():
    with pytest.raises(ValueError, match="sca"):
        ControllerStructure(sca="PD")
    with pytest.raises(ValueError, match="f2_f1"):
        Q.replace(f2_f1=-1.0)
    with pytest.raises(ValueError, match="servo_natural_frequency"):
        Q.replace(servo_natural_frequency=float("nan"))
    with pytest.raises(ValueError, match="no rotor"):
        controlled_system("1mass", ControllerStructure(feedback_actuator="ideal"))
