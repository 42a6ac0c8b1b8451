"""Tests of :mod:`swashlab.design.analysis.metrics` against closed forms and python-control.

Every tolerance is justified where it is used.  Two numbers recur:

* ``ROOT_RTOL = 1e-9``: the module refines roots with ``brentq`` to ≈1e-14 relative on an exact
  (modal / Schur) evaluation of ``G(jω)`` whose rounding error is ≲ cond(V)·eps ≈ 1e-13 for these
  well-conditioned systems; 1e-9 leaves four orders of margin and is still 1000× tighter than
  the 1e-6 the optimiser needs.
* dense-grid comparisons are only "to the grid's resolution": the answer must lie between the
  grid points that bracket it.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import block_diag, qr

from swashlab.design.analysis import metrics as m

ROOT_RTOL = 1e-9
HALF_POWER_DB = -10.0 * math.log10(2.0)  # |G| = |G(0)|/√2 exactly, the closed forms' level

System = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]


def describe(A, B, C, D) -> str:
    """The system in full precision, for failure messages."""
    with np.printoptions(precision=17, suppress=False, linewidth=120):
        return f"\nA={np.asarray(A)!r}\nB={np.asarray(B)!r}\nC={np.asarray(C)!r}\nD={D!r}"


def tf_ss(num, den) -> System:
    """State space of num/den via python-control (B (n,1), C (1,n), D (1,1) arrays)."""
    s = ct.ss(ct.tf(num, den))
    return s.A, s.B, s.C, float(s.D[0, 0])


def second_order(wn: float, zeta: float, k: float = 1.0) -> System:
    return tf_ss([k * wn**2], [1.0, 2.0 * zeta * wn, wn**2])


def random_stable(n: int, rng: np.random.Generator, wlo: float = 1.0, whi: float = 1e3) -> System:
    """A well-scaled random stable system: real modal blocks rotated by a random orthogonal Q.

    Natural frequencies log-uniform in [wlo, whi] rad/s, damping ratios in [0.05, 0.9]; the
    orthogonal similarity keeps cond(A) = spread of |λ| ≤ 1e3 and cond(V) small.
    """
    blocks = []
    k = 0
    while k < n:
        if n - k >= 2 and rng.random() < 0.6:
            wn = 10 ** rng.uniform(math.log10(wlo), math.log10(whi))
            z = rng.uniform(0.05, 0.9)
            s, w = -z * wn, wn * math.sqrt(1.0 - z * z)
            blocks.append(np.array([[s, w], [-w, s]]))
            k += 2
        else:
            blocks.append(np.array([[-(10 ** rng.uniform(math.log10(wlo), math.log10(whi)))]]))
            k += 1
    q, _ = qr(rng.standard_normal((n, n)))
    a = q @ block_diag(*blocks) @ q.T
    return a, rng.standard_normal(n), rng.standard_normal(n), 0.0


def hydraulic_servo(kv: float = 40.0, wh: float = 2 * math.pi * 91, zeta: float = 0.2) -> System:
    """Open loop K_v/(s (s²/ω_h² + 2ζ s/ω_h + 1)) of a hydraulic servo."""
    return tf_ss([kv], [1.0 / wh**2, 2.0 * zeta / wh, 1.0, 0.0])


def unity_feedback(A, B, C, D) -> System:
    """Closed loop y/r of u = r - y around a strictly proper loop (A, B, C)."""
    b = np.asarray(B, float).reshape(-1)
    c = np.asarray(C, float).reshape(-1)
    assert D == 0.0
    return np.asarray(A, float) - np.outer(b, c), b, c, 0.0


def dense_magnitude(A, B, C, D, w: NDArray[np.float64]) -> NDArray[np.float64]:
    """|G(jω)| = |C (jωI − A)⁻¹ B + D|, one LU solve a frequency (an independent evaluation).

    python-control's own formula and LAPACK call (``StateSpace.horner`` without slycot), batched:
    the same floats 15× faster; every 1000th point is checked against python-control, bit for
    bit."""
    n = len(A)
    b = np.reshape(B, (n, 1)).astype(complex)
    c = np.reshape(C, (1, n))
    g = np.empty(len(w))
    for k in range(0, len(w), 8192):  # 8192 n×n complex systems at a time (≤ 8 MB)
        s = 1j * w[k : k + 8192, None, None]
        x = np.linalg.solve(s * np.eye(n) - A, np.broadcast_to(b, (len(s), n, 1)))
        g[k : k + 8192] = np.abs((c @ x)[:, 0, 0] + np.reshape(D, ()))
    sys = ct.ss(A, b.real, c, D)
    spot = np.asarray(ct.frequency_response(sys, w[::1000]).magnitude).reshape(-1)
    np.testing.assert_array_equal(g[::1000], spot)
    return g


# --------------------------------------------------------------------------------------------
# DC gain and validation
# --------------------------------------------------------------------------------------------


def test_dc_gain_signed_and_shapes():
    A, B, C, D = tf_ss([-1.5], [0.01, 1.0])
    assert m.dc_gain(A, B, C, D) == pytest.approx(-1.5, rel=1e-14), describe(A, B, C, D)
    # (n,) vectors and 0-d D give the same; a 0-state system is a pure gain
    assert m.dc_gain(A, B.ravel(), C.ravel(), np.array(D)) == pytest.approx(-1.5, rel=1e-14), (
        describe(A, B, C, D)
    )
    assert m.dc_gain(np.zeros((0, 0)), np.zeros(0), np.zeros(0), -1.5) == -1.5


def test_dc_gain_singular_a():
    # K/s: +inf for K > 0, -inf for K < 0 (limit s → 0+)
    assert m.dc_gain([[0.0]], [1.0], [2.0], 0.0) == math.inf
    assert m.dc_gain([[0.0]], [1.0], [-2.0], 0.0) == -math.inf
    # double integrator in a Jordan block
    assert m.dc_gain([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [3.0, 0.0], 0.0) == math.inf
    # an unobservable integrator (augmented state not in C): finite G(0) = 2/1 = 2
    A = np.array([[-1.0, 0.0], [1.0, 0.0]])
    B, C = np.array([1.0, 0.0]), np.array([2.0, 0.0])
    assert m.dc_gain(A, B, C, 0.0) == pytest.approx(2.0, rel=1e-12), describe(A, B, C, 0.0)
    # a pole at the origin cancelled by a zero there: s/(s(s+2)) = 1/(s+2) in a 2-state form
    A = np.array([[0.0, 0.0], [0.0, -2.0]])
    B, C = np.array([0.0, 1.0]), np.array([5.0, 1.0])
    assert m.dc_gain(A, B, C, 0.0) == pytest.approx(0.5, rel=1e-12), describe(A, B, C, 0.0)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([[1.0, 2.0]], [1.0], [1.0], 0.0), "square"),
        (([[-1.0]], [1.0, 2.0], [1.0], 0.0), "B must have shape"),
        (([[-1.0, 0], [0, -2]], [1.0, 2.0], [[1.0], [2.0]], 0.0), "C must have shape"),
        (([[-1.0]], [1.0], [1.0], [0.0, 1.0]), "D must be a scalar"),
        (([[np.nan]], [1.0], [1.0], 0.0), "non-finite"),
        (([[-1.0]], [np.inf], [1.0], 0.0), "non-finite"),
        (([[-1.0 + 1j]], [1.0], [1.0], 0.0), "real"),
        (([[-1.0]], ["a"], [1.0], 0.0), "numeric"),
    ],
)
def test_validation(args, match):
    for fn in (m.dc_gain, m.bandwidth_hz, m.resonant_peak, m.loop_margins, m.step_metrics):
        with pytest.raises(ValueError, match=match):
            fn(*args)


def test_validation_of_options():
    sys = tf_ss([1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="drop_db"):
        m.bandwidth_hz(*sys, drop_db=0.0)
    with pytest.raises(ValueError, match="drop_db"):
        m.upper_bandwidth_hz(*sys, drop_db=math.nan)
    with pytest.raises(ValueError, match="frequency_hz"):
        m.phase_deg(*sys, frequency_hz=-1.0)
    with pytest.raises(ValueError, match="settling_band"):
        m.step_metrics(*sys, settling_band=0.0)


# --------------------------------------------------------------------------------------------
# bandwidth
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1.5, -1.5, 2.0])
@pytest.mark.parametrize("tau", [1e-3, 0.05, 2.0])
def test_first_order_bandwidth(k, tau):
    A, B, C, D = tf_ss([k], [tau, 1.0])
    msg = describe(A, B, C, D)
    # half power: exactly 1/(2πτ)
    bw = m.bandwidth_hz(A, B, C, D, drop_db=HALF_POWER_DB)
    assert bw == pytest.approx(1.0 / (2 * math.pi * tau), rel=ROOT_RTOL), msg
    # -3.0 dB exactly: 1/|1 + jωτ| = 10^(-3/20)  ⇒  ω = sqrt(10^(0.3) - 1)/τ
    bw3 = m.bandwidth_hz(A, B, C, D)
    assert bw3 == pytest.approx(math.sqrt(10**0.3 - 1.0) / (2 * math.pi * tau), rel=ROOT_RTOL), msg
    # one crossing: the upper bandwidth is the same frequency (same root, same brentq)
    assert m.upper_bandwidth_hz(A, B, C, D) == bw3, msg


def test_negative_dc_gain_same_bandwidth_and_python_control_fails():
    pos = tf_ss([1.5], [0.02, 1.0])
    neg = tf_ss([-1.5], [0.02, 1.0])
    bw_pos, bw_neg = m.bandwidth_hz(*pos), m.bandwidth_hz(*neg)
    assert math.isfinite(bw_neg), describe(*neg)
    # same |G(jω)| ⇒ the same root; only rounding in the realisation may differ
    assert bw_neg == pytest.approx(bw_pos, rel=1e-12), describe(*neg)
    # python-control compares |G| with the *signed* DC gain: for G(0) < 0 the test
    # "|G| < G(0)·10^(-3/20)" is never true and it returns inf — why we don't use it
    sys_neg = ct.ss(*neg)
    assert ct.bandwidth(sys_neg) == math.inf
    # for a positive DC gain it agrees with us (its bisection converges to ~1e-12 absolute)
    assert ct.bandwidth(ct.ss(*pos)) / (2 * math.pi) == pytest.approx(bw_pos, rel=1e-9)


@pytest.mark.parametrize("zeta", [0.05, 0.1, 0.3, 0.5, 0.65])
@pytest.mark.parametrize("wn", [2 * math.pi * 2.4, 2 * math.pi * 91])
def test_second_order_peak_and_bandwidth(wn, zeta):
    A, B, C, D = second_order(wn, zeta)
    msg = describe(A, B, C, D)
    # -3.01 dB (half power) bandwidth: ω_n sqrt(1 - 2ζ² + sqrt(4ζ⁴ - 4ζ² + 2))
    bw_exact = wn * math.sqrt(1 - 2 * zeta**2 + math.sqrt(4 * zeta**4 - 4 * zeta**2 + 2))
    bw = m.bandwidth_hz(A, B, C, D, drop_db=HALF_POWER_DB)
    assert bw == pytest.approx(bw_exact / (2 * math.pi), rel=ROOT_RTOL), msg
    # the peak 1/(2ζ sqrt(1-ζ²)) at ω_n sqrt(1 - 2ζ²)
    pk = m.resonant_peak(A, B, C, D)
    assert pk.exists, msg
    mr = 1.0 / (2 * zeta * math.sqrt(1 - zeta**2))
    # magnitude: a value at a stationary point, error O(eps); 1e-9 dB ≈ 1e-10 relative
    assert pk.magnitude_db == pytest.approx(20 * math.log10(mr), abs=1e-9), msg
    assert pk.magnitude == pytest.approx(mr, rel=1e-10), msg
    # location: the brief asks for 1e-8 relative; the root of d|G|²/dω is simple and refined by
    # brentq to 1e-14, the derivative being exact — 1e-8 holds even for the flat ζ = 0.65 peak
    wp = wn * math.sqrt(1 - 2 * zeta**2)
    assert pk.frequency_hz == pytest.approx(wp / (2 * math.pi), rel=1e-8), msg


@pytest.mark.parametrize(
    "sys",
    [
        second_order(10.0, 1 / math.sqrt(2)),  # Butterworth: maximally flat, rounding ripple
        second_order(10.0, 1.0),
        tf_ss([2.0], [0.1, 1.0]),
        tf_ss([-1.5], [1.0, 3.0, 3.0, 1.0]),  # (s+1)^3: defective A, Schur evaluation path
    ],
)
def test_monotone_response_has_no_peak(sys):
    pk = m.resonant_peak(*sys)
    assert not pk.exists, describe(*sys)
    assert pk.magnitude_db == 0.0, (pk, describe(*sys))
    assert math.isnan(pk.frequency_hz), (pk, describe(*sys))
    assert pk.magnitude == pytest.approx(abs(m.dc_gain(*sys)), rel=1e-12), describe(*sys)


def test_rising_response_peak_at_infinity():
    # (s + 1)/(0.1 s + 1): |G| rises monotonically from 1 to |D| = 10, no local maximum
    sys = tf_ss([1.0, 1.0], [0.1, 1.0])
    pk = m.resonant_peak(*sys)
    assert not pk.exists, describe(*sys)
    assert pk.frequency_hz == math.inf, (pk, describe(*sys))
    assert pk.magnitude_db == pytest.approx(20.0, rel=1e-12), (pk, describe(*sys))
    # |G| never drops below -3 dB: both bandwidths are inf
    assert m.bandwidth_hz(*sys) == math.inf, describe(*sys)
    assert m.upper_bandwidth_hz(*sys) == math.inf, describe(*sys)


def test_unstable_system_is_reported():
    unstable = tf_ss([1.0], [1.0, -1.0])  # 1/(s - 1)
    msg = describe(*unstable)
    assert not m.is_stable(unstable[0]), msg
    assert math.isnan(m.bandwidth_hz(*unstable)), msg
    assert math.isnan(m.upper_bandwidth_hz(*unstable)), msg
    pk = m.resonant_peak(*unstable)
    assert not pk.exists and math.isnan(pk.magnitude_db) and math.isnan(pk.frequency_hz), msg
    st = m.step_metrics(*unstable)
    assert all(math.isnan(v) for v in (st.rise_time_s, st.settling_time_s, st.final_value)), msg
    # the analytic |G(jω)| = 1/sqrt(1 + ω²) is still available on request: 1/(2π) Hz
    bw = m.bandwidth_hz(*unstable, drop_db=HALF_POWER_DB, require_stable=False)
    assert bw == pytest.approx(1 / (2 * math.pi), rel=ROOT_RTOL), describe(*unstable)
    # marginal: an integrator or an undamped mode is not stable
    assert not m.is_stable([[0.0]])
    assert not m.is_stable([[0.0, 1.0], [-4.0, 0.0]])
    assert m.is_stable([[-1e-3]])
    assert m.is_stable(np.zeros((0, 0)))
    # open-loop integrator: infinite DC gain ⇒ nan bandwidth even without the stability test
    integ = tf_ss([40.0], [1.0, 0.0])
    assert math.isnan(m.bandwidth_hz(*integ, require_stable=False)), describe(*integ)


def test_upper_bandwidth_resonance_crossing_back_above():
    # lag 1/(s+1) in series with a light mode at 10 rad/s (ζ = 0.02): |G| drops below -3 dB near
    # 1 rad/s (|G(2j)| ≈ 0.47), then the resonance (+28 dB on top of the lag's -20 dB) rises
    # back above the line
    lag = ct.tf([1.0], [1.0, 1.0])
    mode = ct.tf([100.0], [1.0, 0.4, 100.0])
    s = ct.ss(lag * mode)
    A, B, C, D = s.A, s.B, s.C, float(s.D[0, 0])
    msg = describe(A, B, C, D)
    bw = m.bandwidth_hz(A, B, C, D)
    up = m.upper_bandwidth_hz(A, B, C, D)
    assert up > 1.5 * bw, msg
    level = 10 ** (-3 / 20)  # G(0) = 1
    for f in (bw, up):
        g = abs(m.frequency_response(A, B, C, D, f))
        assert g == pytest.approx(level, rel=1e-12), msg  # both are roots to ≈1e-14
    # dense check: above -3 dB on [0, bw), below on (bw, f1), above again, below after `up`
    f = np.geomspace(1e-4, 1e4, 100_001)
    g = np.abs(m.frequency_response(A, B, C, D, f))
    assert np.all(g[f < bw * (1 - 1e-9)] > level), msg
    assert np.all(g[f > up * (1 + 1e-9)] < level), msg
    assert np.any(g[(f > bw) & (f < up)] > level), msg
    # the resonance peak is a local maximum below the DC level? no: above the line, below DC
    pk = m.resonant_peak(A, B, C, D)
    assert pk.exists and pk.magnitude_db > -3.0, msg
    # a large feedthrough keeps |G| above the line for good: with D = 5, G(0) = 6 and the line
    # 6·10^(-3/20) = 4.25 < |G(∞)| = 5, so the upper bandwidth is inf
    assert m.upper_bandwidth_hz(A, B, C, 5.0) == math.inf, msg
    # a smaller one (D = 1: line 1.42 > |D|) still ends below the line
    assert math.isfinite(m.upper_bandwidth_hz(A, B, C, 1.0)), msg


def test_hydraulic_servo_closed_loop_bandwidth():
    kv, wh, zeta = 40.0, 2 * math.pi * 91, 0.2
    A, B, C, D = unity_feedback(*hydraulic_servo(kv, wh, zeta))
    msg = describe(A, B, C, D)
    assert m.is_stable(A), msg
    bw = m.bandwidth_hz(A, B, C, D)
    # T = 1/(1 + (s/K_v)(s²/ω_h² + 2ζs/ω_h + 1)) is ≈ the first-order K_v/(s + K_v) because
    # K_v/ω_h = 0.07: the hydraulic factor perturbs |T(jK_v)| by O(2ζK_v/ω_h + (K_v/ω_h)²) ≈ 3 %
    # (the dominant real pole moves from 40 to 41 rad/s).  10 % is a safe bound for that.
    assert bw == pytest.approx(kv / (2 * math.pi), rel=0.10), msg
    assert m.upper_bandwidth_hz(A, B, C, D) == bw, msg
    # the hydraulic resonance shows as a local maximum near 91 Hz, far below the DC level
    pk = m.resonant_peak(A, B, C, D)
    assert pk.exists and 70 < pk.frequency_hz < 95 and pk.magnitude_db < -6.0, (pk, msg)


def test_hydraulic_servo_open_loop_margins():
    kv, wh, zeta = 40.0, 2 * math.pi * 91, 0.2
    L = hydraulic_servo(kv, wh, zeta)
    lm = m.loop_margins(*L)
    # phase crossover exactly at ω_h, where |L| = K_v/(2ζω_h) ⇒ GM = 2ζω_h/K_v
    assert lm.phase_crossover_hz == pytest.approx(91.0, rel=ROOT_RTOL), describe(*L)
    assert lm.gain_margin == pytest.approx(2 * zeta * wh / kv, rel=ROOT_RTOL), describe(*L)
    gm, pm, sm, _, wgc, _ = ct.stability_margins(ct.ss(*L))
    # python-control's polynomial method on this 3rd-order loop is accurate to ~1e-12
    msg = (lm, describe(*L))
    assert lm.gain_margin == pytest.approx(gm, rel=1e-9), msg
    assert lm.phase_margin_deg == pytest.approx(pm, abs=1e-8), msg
    assert lm.gain_crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-9), msg
    assert lm.stability_margin == pytest.approx(sm, rel=1e-9), msg
    # open-loop metrics: the integrator makes the DC gain infinite
    assert m.dc_gain(*L) == math.inf, msg
    assert math.isnan(m.resonant_peak(*L).magnitude_db), msg


# --------------------------------------------------------------------------------------------
# random systems against dense python-control frequency responses
# --------------------------------------------------------------------------------------------


def grid_largest_local_max(w, g):
    """Largest strict interior local maximum of sampled g (prominence above 1e-12 rel)."""
    inner = (g[1:-1] > g[:-2] * (1 + 1e-12)) & (g[1:-1] > g[2:] * (1 + 1e-12))
    idx = np.nonzero(inner)[0] + 1
    if idx.size == 0:
        return None
    return int(idx[np.argmax(g[idx])])


# 12 systems (python-control evaluates 1e5 points in ~2 s each); an offline sweep of 600 random
# 2–10-state systems (ζ down to 0.005, D ≠ 0) against 4e5-point grids found no discrepancy
@pytest.mark.parametrize("seed", range(12))
def test_random_systems_bandwidth_and_peak_vs_dense_grid(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 9))
    A, B, C, D = random_stable(n, rng)
    msg = describe(A, B, C, D)
    lam = np.abs(np.linalg.eigvals(A))
    # 1e5 log points from 1e-3× the slowest to 1e3× the fastest pole: ratio 1.0003 per step
    w = np.geomspace(1e-3 * lam.min(), 1e3 * lam.max(), 100_000)
    g = dense_magnitude(A, B, C, D, w)
    g0 = abs(m.dc_gain(A, B, C, D))
    level = g0 * 10 ** (-3 / 20)

    bw = 2 * math.pi * m.bandwidth_hz(A, B, C, D)
    below = np.nonzero(g < level)[0]
    assert below.size and below[0] > 0, msg
    i = below[0]
    # to the grid's resolution: between the last sample above and the first below (plus the
    # 1e-12 relative rounding of two independent evaluations)
    assert w[i - 1] * (1 - 1e-12) <= bw <= w[i] * (1 + 1e-12), (bw, w[i - 1], w[i], msg)

    up = 2 * math.pi * m.upper_bandwidth_hz(A, B, C, D)
    j = np.nonzero(g >= level)[0][-1]
    assert w[j] * (1 - 1e-12) <= up <= w[j + 1] * (1 + 1e-12), (up, w[j], w[j + 1], msg)

    pk = m.resonant_peak(A, B, C, D)
    k = grid_largest_local_max(w, g)
    if k is None:
        assert not pk.exists, (pk, msg)
        return
    assert pk.exists, (pk, msg)
    wp = 2 * math.pi * pk.frequency_hz
    assert w[k - 1] <= wp <= w[k + 1], (pk, w[k - 1 : k + 2], msg)
    # the sampled maximum is below the true one by ≤ |d²g/dω²|·Δω²/8 — with Δω/ω = 3e-4 and
    # ζ ≥ 0.05 that is < 1e-5 relative; and the true maximum is never below a sample
    assert g[k] * (1 - 1e-12) <= pk.magnitude <= g[k] * (1 + 1e-5), (pk, g[k], msg)
    assert pk.magnitude_db == pytest.approx(20 * math.log10(pk.magnitude / g0), abs=1e-12)


def control_margins_in_range(L, w_max):
    """python-control's margins with its selection rules, over crossings below w_max only.

    Its polynomial root finding reports spurious phase crossovers at ~1e8 rad/s (|L| ~ 1e-15,
    where Im L is below the rounding of the polynomial coefficients); they are dropped.
    """
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(L, returnall=True)
    keep = wpc < w_max
    gm, wpc = gm[keep], wpc[keep]
    if gm.size and not np.all(np.isinf(gm)):
        i = int(np.argmin(np.abs(np.log(gm))))
        gm1, wpc1 = gm[i], wpc[i]
    else:
        gm1, wpc1 = math.inf, math.nan
    i = int(np.argmin(np.abs(pm)))
    return gm1, pm[i], wpc1, wgc[i], sm, wms


@pytest.mark.parametrize("seed", range(24))
def test_random_loop_margins_vs_python_control(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(4, 8))
    A, B, C, _ = random_stable(n, rng, 1.0, 100.0)
    g0 = m.dc_gain(A, B, C, 0.0)
    # L = K/(G(0)) · G(s)/s: an integrating loop with crossover near K rad/s
    kgain = rng.uniform(1.0, 20.0)
    Ai = np.block([[A, np.zeros((n, 1))], [C[None, :], np.zeros((1, 1))]])
    Bi = np.concatenate([B, [0.0]])
    Ci = np.concatenate([np.zeros(n), [kgain / g0]])
    msg = describe(Ai, Bi, Ci, 0.0)
    lm = m.loop_margins(Ai, Bi, Ci, 0.0)
    L = ct.ss(Ai, Bi[:, None], Ci[None, :], 0.0)
    gm, pm, wpc, wgc, sm_all, _ = control_margins_in_range(L, 1e3 * 100.0)
    # python-control roots a degree-2(n+1) polynomial whose coefficients span ~1e20: its
    # crossings are accurate to ~1e-10 relative here (measured worst 1e-12), so 1e-7
    if math.isinf(gm):
        assert math.isinf(lm.gain_margin), (lm, msg)
    else:
        assert lm.gain_margin == pytest.approx(gm, rel=1e-7), (lm, gm, msg)
        assert 2 * math.pi * lm.phase_crossover_hz == pytest.approx(wpc, rel=1e-7), (lm, msg)
    assert lm.phase_margin_deg == pytest.approx(pm, abs=1e-7), (lm, pm, msg)
    assert 2 * math.pi * lm.gain_crossover_hz == pytest.approx(wgc, rel=1e-7), (lm, msg)
    # our stability margin is the infimum over ω ≥ 0 *including* ω → ∞ (|1 + L(∞)| = 1), the
    # other only compares stationary points: ours ≤ theirs, equal when ours is interior
    sm = float(np.min(sm_all)) if np.size(sm_all) else math.inf
    assert lm.stability_margin <= sm * (1 + 1e-9), (lm, sm, msg)
    if math.isfinite(lm.stability_margin_hz) and lm.stability_margin_hz > 0:
        assert lm.stability_margin == pytest.approx(sm, rel=1e-7), (lm, sm, msg)
    # self-consistency: |L(jω_gc)| = 1 and Im L(jω_pc) = 0 to rounding
    lgc = m.frequency_response(Ai, Bi, Ci, 0.0, lm.gain_crossover_hz)
    assert abs(lgc) == pytest.approx(1.0, rel=1e-12), msg
    if math.isfinite(lm.phase_crossover_hz):
        lpc = m.frequency_response(Ai, Bi, Ci, 0.0, lm.phase_crossover_hz)
        assert abs(lpc.imag) <= 1e-11 * abs(lpc) and lpc.real < 0, msg


def test_loop_margins_closed_forms():
    # L = K/(s(s+1)(s+2)): phase crossover at √2 rad/s where |L| = K/6 ⇒ GM = 6/K
    L = tf_ss([2.0], [1.0, 3.0, 2.0, 0.0])
    lm = m.loop_margins(*L)
    assert lm.gain_margin == pytest.approx(3.0, rel=ROOT_RTOL), describe(*L)
    assert lm.gain_margin_db == pytest.approx(20 * math.log10(3.0), rel=ROOT_RTOL), describe(*L)
    assert lm.phase_crossover_hz == pytest.approx(math.sqrt(2) / (2 * math.pi), rel=ROOT_RTOL), (
        describe(*L)
    )
    # no crossing at all: |L| < 1 everywhere and the phase stays above -90°
    L = tf_ss([0.5], [1.0, 1.0])
    lm = m.loop_margins(*L)
    assert lm.gain_margin == math.inf and lm.phase_margin_deg == math.inf, lm
    assert math.isnan(lm.gain_crossover_hz) and math.isnan(lm.phase_crossover_hz), lm
    gm, pm, *_ = ct.stability_margins(ct.ss(*L))
    assert gm == math.inf and pm == math.inf
    # a negative DC loop gain is a phase crossover at DC (as in python-control): GM = 1/1.5
    L = tf_ss([-1.5], [0.1, 1.0])
    lm = m.loop_margins(*L)
    msg = (lm, describe(*L))
    assert lm.phase_crossovers_hz[0] == 0.0, msg
    # 1/|G(0)| from one linear solve: rounding only
    assert lm.gain_margin == pytest.approx(1 / 1.5, rel=1e-12), msg
    gm, pm, *_ = ct.stability_margins(ct.ss(*L))
    # python-control's polynomial roots on this 1st-order loop: ~1e-15, so 1e-9 is generous
    assert lm.gain_margin == pytest.approx(gm, rel=1e-9), msg
    assert lm.phase_margin_deg == pytest.approx(pm, abs=1e-8), msg


# --------------------------------------------------------------------------------------------
# phase
# --------------------------------------------------------------------------------------------


def test_phase_continuous_from_dc():
    # (s+1)^-3 (defective A): -3 atan(ω), below -180° past ω = √3 — no +160° wrap
    sys = tf_ss([1.0], [1.0, 3.0, 3.0, 1.0])
    f = np.array([0.0, 0.1, 1.0, 3.0, 100.0]) / (2 * math.pi)
    expected = -3 * np.degrees(np.arctan(2 * math.pi * f))
    # the phase of an exact G(jω): rounding only, 1e-9° is generous
    np.testing.assert_allclose(m.phase_deg(*sys, f), expected, atol=1e-9, err_msg=describe(*sys))
    assert m.phase_deg(*sys, 3 / (2 * math.pi)) < -200.0, describe(*sys)
    # light second-order mode: -atan2(2ζωω_n, ω_n² - ω²) through -90° to almost -180°
    wn, zeta = 2 * math.pi * 2.4, 0.02
    sys = second_order(wn, zeta)
    for r in (0.5, 0.99, 1.0, 1.01, 3.0):
        w = r * wn
        exp = -math.degrees(math.atan2(2 * zeta * w * wn, wn**2 - w**2))
        got = m.phase_deg(*sys, w / (2 * math.pi))
        assert got == pytest.approx(exp, abs=1e-9), (r, describe(*sys))


def test_phase_relative_to_negative_dc_sign():
    # pure gain -1.5 (0 states) reads 0°
    assert m.phase_deg(np.zeros((0, 0)), np.zeros(0), np.zeros(0), -1.5, 10.0) == 0.0
    # -1.5/(τs + 1) at its corner reads -45° (not +135°); the lag is +45°
    tau = 0.01
    sys = tf_ss([-1.5], [tau, 1.0])
    fc = 1 / (2 * math.pi * tau)
    assert m.phase_deg(*sys, fc) == pytest.approx(-45.0, abs=1e-10), describe(*sys)
    assert m.phase_lag_deg(*sys, fc) == pytest.approx(45.0, abs=1e-10), describe(*sys)
    # non-minimum phase (1 - s)/(1 + s): -2 atan(ω), continuous to -180°
    sys = tf_ss([-1.0, 1.0], [1.0, 1.0])
    assert m.phase_deg(*sys, 10 / (2 * math.pi)) == pytest.approx(
        -2 * math.degrees(math.atan(10.0)), abs=1e-9
    ), describe(*sys)
    # integrator K/s with K < 0: starts at -90° relative to the sign of K
    sys = tf_ss([-3.0], [1.0, 0.0])
    assert m.phase_deg(*sys, [0.0, 1.0]) == pytest.approx([-90.0, -90.0], abs=1e-9), describe(*sys)


# --------------------------------------------------------------------------------------------
# poles
# --------------------------------------------------------------------------------------------


def test_poles_natural_frequency_and_damping():
    wn, zeta = 2 * math.pi * 91, 0.2
    A = np.block(
        [[second_order(wn, zeta)[0], np.zeros((2, 1))], [np.zeros((1, 2)), np.zeros((1, 1))]]
    )
    p = m.poles(A)
    assert p.values.shape == (3,)
    assert p.natural_frequency_hz[0] == 0.0 and math.isnan(p.damping_ratio[0])
    np.testing.assert_allclose(p.natural_frequency_hz[1:], [91.0, 91.0], rtol=1e-12)
    np.testing.assert_allclose(p.damping_ratio[1:], [zeta, zeta], rtol=1e-12)
    assert p.values[1].imag < 0 < p.values[2].imag
    with pytest.raises(ValueError, match="square"):
        m.poles(np.zeros((2, 3)))


# --------------------------------------------------------------------------------------------
# step response
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1.0, -1.5])
@pytest.mark.parametrize("zeta", [0.1, 0.2, 0.5])
def test_step_second_order_closed_forms(k, zeta):
    wn = 10.0
    sys = second_order(wn, zeta, k)
    st = m.step_metrics(*sys)
    msg = describe(*sys)
    wd = wn * math.sqrt(1 - zeta**2)
    # exact: overshoot exp(-πζ/√(1-ζ²)), peak time π/ω_d; the response is exact (matrix
    # exponential) and the extremum a brentq root of y' — 1e-9 relative is rounding-limited
    assert st.overshoot_pct == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-9
    ), msg
    assert st.peak_time_s == pytest.approx(math.pi / wd, rel=1e-9), msg
    assert st.final_value == pytest.approx(k, rel=1e-12), msg
    assert st.peak_value * np.sign(k) > abs(k), (st, msg)
    assert st.undershoot_pct == 0.0, (st, msg)


@pytest.mark.parametrize("tau", [1e-3, 0.5])
def test_step_first_order_closed_forms(tau):
    sys = tf_ss([-1.5], [tau, 1.0])
    st = m.step_metrics(*sys)
    # y = y_f (1 - e^{-t/τ}): 10→90 % takes τ ln 9, the 2 % band is entered at τ ln 50
    assert st.rise_time_s == pytest.approx(tau * math.log(9.0), rel=1e-9), describe(*sys)
    assert st.settling_time_s == pytest.approx(tau * math.log(50.0), rel=1e-9), describe(*sys)
    assert st.overshoot_pct == 0.0 and st.peak_time_s == math.inf, (st, describe(*sys))
    assert st.peak_value == st.final_value == pytest.approx(-1.5, rel=1e-12), describe(*sys)


def step_cases():
    cases = [
        ("2nd order", second_order(10.0, 0.2)),
        ("2nd order negative", second_order(2 * math.pi * 2.4, 0.1, -1.5)),
        ("hydraulic servo", unity_feedback(*hydraulic_servo())),
        ("non-minimum phase", tf_ss([-0.5, 1.0], [1.0, 2.0, 1.0])),  # (1 - s/2)/(s+1)², defective
        ("feedthrough", tf_ss([0.5, 1.0], [1.0, 1.0])),  # y(0) = D = 0.5
    ]
    for seed in range(8):
        rng = np.random.default_rng(2000 + seed)
        cases.append((f"random {seed}", random_stable(int(rng.integers(4, 9)), rng, 1.0, 100.0)))
    return cases


@pytest.mark.parametrize(("name", "sys"), step_cases(), ids=[c[0] for c in step_cases()])
def test_step_metrics_vs_step_info(name, sys):
    A, B, C, D = sys
    msg = describe(A, B, C, D)
    st = m.step_metrics(A, B, C, D)
    assert math.isfinite(st.settling_time_s), (st, msg)
    t_end = 1.5 * st.settling_time_s + 1e-3
    t = np.linspace(0.0, t_end, 100_001)
    dt = t[1] - t[0]
    sys_c = ct.ss(A, np.reshape(B, (-1, 1)), np.reshape(C, (1, -1)), D)
    info = ct.step_info(sys_c, T=t)
    # step_info reads crossings off the samples: each of its rise-time ends is late by < dt,
    # its settling time is the first sample after the last one outside the band
    assert st.rise_time_s == pytest.approx(info["RiseTime"], abs=1.01 * dt), (st, info, msg)
    assert st.settling_time_s == pytest.approx(info["SettlingTime"], abs=1.01 * dt), (st, info, msg)
    # the sampled maximum is below the exact one by ≤ max|y''|·dt²/8 (here ≲ 1e-7 %)
    y = ct.step_response(sys_c, T=t).outputs.reshape(-1)
    curv = float(np.max(np.abs(np.diff(y, 2)))) / dt**2
    os_tol = 100 * curv * dt**2 / 8 / abs(st.final_value) + 1e-9
    assert info["Overshoot"] - 1e-9 <= st.overshoot_pct <= info["Overshoot"] + os_tol, (
        st,
        info,
        msg,
    )
    assert st.undershoot_pct == pytest.approx(info["Undershoot"], abs=os_tol), (st, info, msg)
    assert st.final_value == pytest.approx(info["SteadyStateValue"], rel=1e-9)
    if st.overshoot_pct > 0 and st.peak_time_s > 0:
        assert (
            abs(st.peak_time_s - info["PeakTime"]) <= 2 * dt or abs(st.peak_value) < info["Peak"]
        ), (st, info, msg)


def test_step_edge_cases():
    # pure gain: y ≡ D from t = 0
    st = m.step_metrics(np.zeros((0, 0)), np.zeros(0), np.zeros(0), -1.5)
    assert st.rise_time_s == 0.0 and st.settling_time_s == 0.0 and st.final_value == -1.5
    # zero DC gain (s/(s+1)): relative metrics undefined
    st = m.step_metrics(*tf_ss([1.0, 0.0], [1.0, 1.0]))
    assert math.isnan(st.rise_time_s) and st.final_value == 0.0
    # an integrator has no final value
    st = m.step_metrics(*tf_ss([1.0], [1.0, 0.0]))
    assert math.isnan(st.settling_time_s) and math.isnan(st.final_value)


# --------------------------------------------------------------------------------------------
# degenerate and marginal systems
# --------------------------------------------------------------------------------------------


def test_flat_responses_give_no_spurious_crossings():
    # an all-pass (5th-order Padé delay): |G| ≡ 1 = |G(0)|, so |L| = 1 everywhere — no isolated
    # gain crossover, no peak; its companion-form A is badly scaled (‖A‖ ~ 1e10) yet G(0) = 1
    num, den = ct.pade(0.01, 5)
    sys = tf_ss(num, den)
    assert m.dc_gain(*sys) == pytest.approx(1.0, rel=1e-9), describe(*sys)
    pk = m.resonant_peak(*sys)
    assert not pk.exists and pk.magnitude_db == 0.0, pk
    lm = m.loop_margins(*sys)
    assert lm.gain_crossovers_hz == () and lm.phase_margin_deg == math.inf, lm
    assert lm.gain_margin == pytest.approx(1.0, rel=1e-9), lm
    # |L(0)| = 1 with a flat start: only the real crossover of the resonance is reported
    sys = second_order(10.0, 1e-4)
    lm = m.loop_margins(*sys)
    assert len(lm.gain_crossovers_hz) == 1, lm
    _, pm, *_ = ct.stability_margins(ct.ss(*sys))
    assert lm.phase_margin_deg == pytest.approx(pm, abs=1e-8)
    # a pure gain as a loop: no crossing at all, and a phase of exactly 0° (not a crossover)
    lm = m.loop_margins(np.zeros((0, 0)), np.zeros(0), np.zeros(0), 0.5)
    assert lm.phase_crossovers_hz == () and lm.gain_crossovers_hz == (), lm


def test_double_integrator_margins():
    # L = 1/s²: the phase sits on -180° everywhere (no isolated phase crossover), |L| = 1 at
    # 1 rad/s with PM = 0 and |1 + L(j1)| = 0 — as python-control reports
    L = tf_ss([1.0], [1.0, 0.0, 0.0])
    lm = m.loop_margins(*L)
    gm, pm, sm, *_ = ct.stability_margins(ct.ss(*L))
    assert lm.gain_margin == gm == math.inf, lm
    assert lm.stability_margin == pytest.approx(sm, abs=1e-12), lm
    assert lm.phase_margin_deg == pytest.approx(pm, abs=1e-9), lm
    assert lm.gain_crossover_hz == pytest.approx(1 / (2 * math.pi), rel=ROOT_RTOL), lm
    assert lm.stability_margin == pytest.approx(0.0, abs=1e-12), lm
    assert m.phase_deg(*L, [0.0, 0.01, 100.0]) == pytest.approx([-180.0] * 3, abs=1e-9)


def test_marginal_poles_and_zeros_phase_convention():
    # 1/(s(s² + 4)): -90° below the undamped pole at 2 rad/s, -270° above it (the limit of a
    # damped pole), never the +90° a principal-value unwrap could give
    sys = tf_ss([1.0], [1.0, 0.0, 4.0, 0.0])
    f = np.array([0.5, 3.0, 100.0]) / (2 * math.pi)
    assert m.phase_deg(*sys, f) == pytest.approx([-90.0, -270.0, -270.0], abs=1e-9)
    # (s² + 100)/(s + 10)²: +180° over the undamped zero at 10 rad/s
    sys = tf_ss([1.0, 0.0, 100.0], [1.0, 20.0, 100.0])
    exp = 180.0 - 2 * math.degrees(math.atan(62.0 / 10.0))
    assert m.phase_deg(*sys, 62.0 / (2 * math.pi)) == pytest.approx(exp, abs=1e-9)
    # a zero at the origin: s/(s + 1) starts at +90°, G(0) = 0 so no bandwidth
    sys = tf_ss([1.0, 0.0], [1.0, 1.0])
    exp = [90.0, 90.0 - math.degrees(math.atan(2 * math.pi * 1e-3))]
    assert m.phase_deg(*sys, [0.0, 1e-3]) == pytest.approx(exp, abs=1e-9)
    assert m.dc_gain(*sys) == 0.0 and math.isnan(m.bandwidth_hz(*sys))


def test_rotated_triple_integrator():
    # 1/s³ + 1/(s + 2) in a random orthonormal basis: the Jordan chain at 0 is computed as
    # eigenvalues ~3e-6 (eps^(1/3)); it is still recognised as a triple pole at the origin
    q, _ = qr(np.random.default_rng(0).standard_normal((4, 4)))
    j = np.zeros((4, 4))
    j[0, 1] = j[1, 2] = 1.0
    j[3, 3] = -2.0
    A, B, C = q @ j @ q.T, q @ np.array([0.0, 0.0, 1.0, 1.0]), np.array([1.0, 0, 0, 1.0]) @ q.T
    msg = describe(A, B, C, 0.0)
    assert m.dc_gain(A, B, C, 0.0) == math.inf, msg
    assert not m.is_stable(A), msg
    w = 2 * math.pi * np.array([0.1, 1.0, 10.0])
    g = 1 / (1j * w) ** 3 + 1 / (1j * w + 2)
    got = m.phase_deg(A, B, C, 0.0, w / (2 * math.pi))
    # continuous from -270° at DC; equal to the principal angle modulo 360°.  Next to the
    # perturbed chain (δ ~ 3e-6) G(jω) of the floating-point matrix is accurate only to
    # ~eps/ω³; the phase is anchored at ω0 = sqrt(δ·ω_feature) ≈ 1e-3 where that is ~2e-8 rad:
    # 1e-5° tolerance
    wrapped = np.mod(got - np.degrees(np.angle(g)) + 180.0, 360.0) - 180.0
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-5, err_msg=msg)
    assert -290.0 < got[0] < -270.0, (got, msg)
