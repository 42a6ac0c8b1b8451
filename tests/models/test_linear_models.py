"""Linear models against the thesis figures, Merritt's formulas and python-control/scipy."""

import warnings

import casadi as ca
import control
import numpy as np
import pytest
import scipy.signal

from swashlab.models import build, linear_model, thesis
from swashlab.models.plants import KINDS

P = thesis()
FREQ_HZ = np.logspace(-2, 3.3, 300)


def _closed(kind):
    return linear_model(kind).numeric(P)


def _response(ss, output, input, f_hz=FREQ_HZ):
    a, b, c, d = ss.channel(output, input)
    n = a.shape[0]
    return np.array([c @ np.linalg.solve(2j * np.pi * f * np.eye(n) - a, b) + d for f in f_hz])


def test_one_mass_hydraulic_mode_is_91_hz():
    # thesis 2.2.3 / fig. 2.5: 91 Hz; the tolerance is 2 %.
    poles = linear_model("1mass", "open").numeric(P).poles()
    oscillatory = poles[np.abs(poles.imag) > 1.0]
    f_n = np.abs(oscillatory[0]) / (2 * np.pi)
    assert f_n == pytest.approx(91.0, rel=0.02), poles


def test_hydraulic_frequency_matches_merritt_on_random_parameters():
    # Merritt 6.2: omega_h = sqrt(4 beta A²/(V_t M)) when the load spring is negligible; the
    # residual K_ce·B/A² correction is < 1e-5 here, so 1 % is a loose bound.
    rng = np.random.default_rng(7)
    model = linear_model("1mass", "open")
    for _ in range(40):
        p = P.replace(
            bulk_modulus=rng.uniform(0.7e9, 1.8e9),
            piston_area=rng.uniform(3e-4, 1.5e-3),
            chamber_volume=rng.uniform(2e-5, 2e-4),
            one_mass_total_mass=rng.uniform(5.0, 200.0),
            one_mass_load_damping=rng.uniform(0.0, 2000.0),
            one_mass_load_stiffness=0.0,
        )
        poles = model.numeric(p).poles()
        f_n = np.max(np.abs(poles)) / (2 * np.pi)
        expected = p.hydraulic_natural_frequency_hz(p.one_mass_total_mass)
        assert f_n == pytest.approx(expected, rel=0.01), p


@pytest.mark.parametrize("kind", KINDS)
def test_steady_state_gain_is_minus_b_over_a(kind):
    # thesis 3.1.4.1.5: a -1 cm pilot input gives +1.5 cm (b/a = 1.5, opposite signs).
    ss = _closed(kind)
    gain = ss.dc_gain()[ss.outputs.index(next(s for s in ss.outputs if s.name == "x_p")), 0]
    assert gain == pytest.approx(-1.5, rel=1e-10)
    p = P.replace(lever_a=2.0, lever_b=3.3)
    ss = linear_model(kind).numeric(p)
    assert ss.dc_gain()[0, 0] == pytest.approx(-3.3 / 2.0, rel=1e-10)


@pytest.mark.parametrize("kind", ["2mass", "3mass"])
def test_rotor_mode_peak_between_2_3_and_2_5_hz(kind):
    # thesis 4.4.2: the rotor mode "approximately at 2.3 Hz", 2.5 Hz in 4.4.3.
    f = np.linspace(1.0, 5.0, 40001)
    g = np.abs(_response(_closed(kind), "x_R", "x_i", f)) / 1.5
    k = int(np.argmax(g))
    assert 2.3 <= f[k] <= 2.5, f[k]
    assert 20 * np.log10(g[k]) > 3.0, "the rotor peak must be visible (> 3 dB above DC)"


def test_two_and_three_mass_cylinder_responses_agree_below_10_hz():
    # thesis fig. 4.2-4.3: "almost equal" up to 10 Hz; the issue asks 0.5 dB and 5°.
    f = np.logspace(-2, 1, 400)
    g2 = _response(_closed("2mass"), "x_p", "x_i", f)
    g3 = _response(_closed("3mass"), "x_p", "x_i", f)
    db = 20 * np.log10(np.abs(g3 / g2))
    deg = np.degrees(np.angle(g3 / g2))
    assert np.max(np.abs(db)) < 0.5 and np.max(np.abs(deg)) < 5.0, (db.max(), deg.max())


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("loop", ["open", "closed"])
def test_frequency_response_agrees_with_python_control(kind, loop):
    # Same A, B, C, D through an independent implementation: agreement to 1e-9 relative to
    # each channel's largest gain (both solve (jωI − A)x = B; cond(A) < 1e4 in closed loop).
    ss = linear_model(kind, loop).numeric(P)
    ours = ss.frequency_response(FREQ_HZ)
    sys = ss.to_control()
    theirs = sys(2j * np.pi * FREQ_HZ)
    scale = np.abs(theirs).max(axis=2, keepdims=True)
    nonzero = scale[..., 0] > 0
    err = (np.abs(ours - theirs) / np.where(scale > 0, scale, 1.0)).max(axis=2)
    assert np.all(err < 1e-9), err
    assert np.all(np.abs(ours).max(axis=2)[~nonzero] == 0)
    assert sys.state_labels == [s.name for s in ss.states]
    assert sys.input_labels == [s.name for s in ss.inputs]
    assert sys.output_labels == [s.name for s in ss.outputs]


@pytest.mark.parametrize("kind", KINDS)
def test_frequency_response_agrees_with_scipy_signal(kind):
    # scipy.signal evaluates a StateSpace through its transfer-function polynomials
    # (ss2tf), which loses digits on a 7th-order system with poles from 2 to 2200 rad/s: we
    # measured 2e-7..3e-5 of the channel's peak gain. 1e-4 bounds that loss; the 1e-9 check
    # is against python-control above. This is why swashlab never goes through polynomials.
    ss = _closed(kind)
    ours = ss.frequency_response(FREQ_HZ)
    for o, name in enumerate(s.name for s in ss.outputs):
        if name not in ("x_p", "x_R", "P_L", "Q_L"):
            continue
        sys = scipy.signal.StateSpace(ss.A, ss.B[:, [0]], ss.C[[o], :], ss.D[[o], [0]])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            _, h = scipy.signal.freqresp(sys, w=2 * np.pi * FREQ_HZ)
        assert np.max(np.abs(h - ours[o, 0])) / np.abs(ours[o, 0]).max() < 1e-4, name


@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_state_matrices_are_well_conditioned(kind):
    ss = _closed(kind)
    assert np.linalg.cond(ss.A) < 1e8
    # The same system in raw SI states is what python-control cannot handle.
    scales = np.array([s.scale for s in ss.states])
    raw = np.diag(scales) @ ss.A @ np.diag(1 / scales)
    assert np.linalg.cond(raw) > 1e10
    assert np.allclose(np.sort_complex(np.linalg.eigvals(raw)), np.sort_complex(ss.poles()))


@pytest.mark.parametrize("kind", KINDS)
def test_sx_and_mx_builds_agree(kind):
    sx = build(kind).linearize().numeric(P)
    mx = build(kind, sym=ca.MX).linearize().numeric(P)
    for name in "ABCD":
        np.testing.assert_allclose(getattr(mx, name), getattr(sx, name), rtol=1e-13, atol=0)


def test_matrices_differentiate_exactly_with_respect_to_layshaft_ratio():
    # d|G(j 2π 3 Hz)|/dK_ls by CasADi against a central difference (step 1e-6 relative:
    # truncation ~1e-12, rounding ~1e-10, so 1e-6 agreement is conservative).
    model = linear_model("2mass")
    p_sym = ca.SX.sym("p", len(P.vector()))
    a, b, c, d = model.abcd(p_sym)
    n = a.shape[0]
    w = 2 * np.pi * 3.0
    big = ca.vertcat(ca.horzcat(-a, -w * ca.SX.eye(n)), ca.horzcat(w * ca.SX.eye(n), -a))
    xr_xi = ca.solve(big, ca.vertcat(b[:, 0], ca.SX.zeros(n)))
    idx = [s.name for s in model.outputs].index("x_R")
    g_re = c[idx, :] @ xr_xi[:n] + d[idx, 0]
    g_im = c[idx, :] @ xr_xi[n:]
    mag = ca.sqrt(g_re**2 + g_im**2)
    k = list(type(P).names()).index("layshaft_ratio")
    grad = ca.Function("g", [p_sym], [mag, ca.gradient(mag, p_sym)[k]])
    value, exact = (float(v) for v in grad(P.vector()))
    h = 1e-6 * P.layshaft_ratio
    up = float(grad(P.replace(layshaft_ratio=P.layshaft_ratio + h).vector())[0])
    down = float(grad(P.replace(layshaft_ratio=P.layshaft_ratio - h).vector())[0])
    assert exact == pytest.approx((up - down) / (2 * h), rel=1e-6)
    assert value == pytest.approx(np.abs(_response(_closed("2mass"), "x_R", "x_i", [3.0])[0]))
    # and python-control's named-signal interface reads the same channel
    sys = _closed("2mass").to_control()
    assert abs(sys["x_R", "x_i"](2j * np.pi * 3.0)) == pytest.approx(value, rel=1e-12)


def test_one_mass_bandwidth_is_near_the_velocity_gain():
    # A valve-controlled cylinder with a stiff hydraulic mode is a first-order loop with
    # time constant 1/K_v (Merritt 7.2), so the -3 dB frequency is close to K_v/(2π) = 6.3 Hz.
    f = np.linspace(1, 20, 20001)
    g = np.abs(_response(_closed("1mass"), "x_p", "x_i", f)) / 1.5
    f_bw = f[np.argmax(g < 10 ** (-3 / 20))]
    assert f_bw == pytest.approx(P.velocity_gain / (2 * np.pi), rel=0.05)
    assert control.ss(*_closed("1mass").channel("x_p", "x_i")).poles().real.max() < 0
