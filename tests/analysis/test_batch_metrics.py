"""Tests of :mod:`swashlab.design.analysis.batch_metrics` against closed forms and a reference.

The reference (:func:`_reference_metrics`) shares nothing with the module's algorithm: it
evaluates ``G(jω)`` through a complex Schur form on a dense log grid (cross-checked against
python-control's ``frequency_response``), brackets on that grid, and refines with
``scipy.optimize.brentq`` on ``|G|²`` and ``d|G|²/dω`` computed by direct complex solves
``(jωI − A)⁻¹B``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from numpy.typing import NDArray
from scipy.optimize import brentq

from swashlab.design.analysis import stability
from swashlab.design.analysis.batch_metrics import (
    FrequencyMetrics,
    batch_frequency_metrics,
    frequency_metrics,
)

TWO_PI = 2.0 * np.pi
HALF_POWER_DB = -10.0 * np.log10(2.0)  # the drop for which |G|² = |G(0)|²/2 exactly


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _tf_ss(num: list[float], den: list[float]) -> tuple[NDArray, NDArray, NDArray, float]:
    A, B, C, D = scipy.signal.tf2ss(num, den)
    return A, B[:, 0], C[0], float(D[0, 0])


def _stack(systems: list[tuple]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    return (
        np.stack([s[0] for s in systems]),
        np.stack([s[1] for s in systems]),
        np.stack([s[2] for s in systems]),
        np.array([s[3] for s in systems], dtype=float),
    )


def _second_order(zeta: NDArray, wn: float) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """ω_n²/(s² + 2ζω_n s + ω_n²) for each ζ, in a state-scaled companion form."""
    N = zeta.size
    A = np.zeros((N, 2, 2))
    A[:, 0, 1] = wn
    A[:, 1, 0] = -wn
    A[:, 1, 1] = -2.0 * zeta * wn
    B = np.zeros((N, 2))
    B[:, 1] = 1.0
    C = np.zeros((N, 2))
    C[:, 0] = wn
    return A, B, C, np.zeros(N)


def _random_modal(
    rng: np.random.Generator, n: int, d_prob: float = 0.3
) -> tuple[NDArray, NDArray, NDArray, float]:
    """Random stable system from a modal form: ζ ∈ [0.02, 0.3], ω_n ∈ [1, 100] rad/s.

    Real 2×2 blocks [[−σ, ω_d], [−ω_d, −σ]] (and a real pole when n is odd), random B and C,
    then a similarity T = Q₁ diag(e^u) Q₂ with u ∈ [−1, 1] (cond(T) ≤ e²).
    """
    Am = np.zeros((n, n))
    for k in range(n // 2):
        zeta = np.exp(rng.uniform(np.log(0.02), np.log(0.3)))
        wn = np.exp(rng.uniform(0.0, np.log(100.0)))
        s, wd = zeta * wn, wn * np.sqrt(1.0 - zeta**2)
        Am[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[-s, wd], [-wd, -s]]
    if n % 2:
        Am[-1, -1] = -np.exp(rng.uniform(0.0, np.log(100.0)))
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = Q1 @ np.diag(np.exp(rng.uniform(-1.0, 1.0, n))) @ Q2
    Ti = np.linalg.inv(T)
    D = 0.3 * rng.standard_normal() if rng.uniform() < d_prob else 0.0
    return T @ Am @ Ti, T @ rng.standard_normal(n), rng.standard_normal(n) @ Ti, D


def _schur_response(A: NDArray, B: NDArray, C: NDArray, D: float, w: NDArray) -> NDArray:
    """G(jω) on a grid: complex Schur form A = Z T Zᴴ, back substitution vectorised over ω."""
    T, Z = scipy.linalg.schur(A, output="complex")
    b = Z.conj().T @ B
    c = C @ Z
    n = A.shape[0]
    s = 1j * w
    y = np.zeros((n, w.size), dtype=complex)
    for i in range(n - 1, -1, -1):
        y[i] = (b[i] + T[i, i + 1 :] @ y[i + 1 :]) / (s - T[i, i])
    return D + c @ y


def _direct(A: NDArray, B: NDArray, C: NDArray, D: float, w: float) -> tuple[complex, complex]:
    """G(jω) and dG/dω = −j C (jωI − A)⁻² B by direct complex solves."""
    M = 1j * w * np.eye(A.shape[0]) - A
    y1 = np.linalg.solve(M, B.astype(complex))
    y2 = np.linalg.solve(M, y1)
    return D + C @ y1, -1j * (C @ y2)


def _reference_metrics(
    A: NDArray, B: NDArray, C: NDArray, D: float, drop_db: float = -3.0, n_grid: int = 100_000
) -> dict[str, float]:
    """Independent reference: dense Schur grid + brentq on direct solves (values in Hz, dB)."""
    lam = np.linalg.eigvals(A)
    dc = float(D - C @ np.linalg.solve(A, B))
    F0 = dc * dc
    L2 = F0 * 10.0 ** (drop_db / 10.0)
    wn = np.abs(lam)
    w = np.logspace(np.log10(1e-2 * wn.min()), np.log10(1e2 * wn.max()), n_grid)
    F = np.abs(_schur_response(A, B, C, D, w)) ** 2

    def f_cross(v: float) -> float:
        return abs(_direct(A, B, C, D, v)[0]) ** 2 - L2

    def f_slope(v: float) -> float:
        g, dg = _direct(A, B, C, D, v)
        return 2.0 * float(np.real(np.conj(g) * dg))

    ww = np.r_[0.0, w]
    s = np.r_[F0 - L2, F - L2]
    while D * D < L2 and s[-1] >= 0.0:  # the last crossing lies beyond the grid
        ww = np.r_[ww, 10.0 * ww[-1]]
        s = np.r_[s, f_cross(ww[-1])]
    change = np.flatnonzero(np.sign(s[:-1]) != np.sign(s[1:]))

    def root(i: int) -> float:
        k = 0
        while True:  # widen if grid and direct-solve rounding disagree at an end point
            lo, hi = ww[max(i - k, 0)], ww[min(i + 1 + k, ww.size - 1)]
            if np.sign(f_cross(lo)) != np.sign(f_cross(hi)):
                return brentq(f_cross, lo, hi, xtol=1e-300, rtol=1e-15)
            k += 1

    bw = ubw = np.inf
    if change.size:
        bw = root(change[0])
        if D * D < L2:
            ubw = root(change[-1])
    # interior local maxima of the sampled |G|² in the peak range, refined on d|G|²/dω
    cand = np.flatnonzero((F[1:-1] >= F[:-2]) & (F[1:-1] > F[2:]) & (w[1:-1] <= 3 * wn.max()))
    best_w, best_F = np.nan, -np.inf
    for k in cand + 1:
        lo, hi = w[k - 1], w[k + 1]
        wp = (
            brentq(f_slope, lo, hi, xtol=1e-300, rtol=1e-15)
            if f_slope(lo) > 0 > f_slope(hi)
            else w[k]
        )
        Fp = abs(_direct(A, B, C, D, wp)[0]) ** 2
        if Fp > best_F:
            best_w, best_F = wp, Fp
    has_peak = bool(np.isfinite(best_w))
    return {
        "dc_gain": dc,
        "bandwidth_hz": bw / TWO_PI,
        "upper_bandwidth_hz": ubw / TWO_PI,
        "peak_hz": best_w / TWO_PI,
        "peak_db": 10.0 * np.log10(best_F / F0) if has_peak else 0.0,
        "has_peak": has_peak,
    }


# --------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------


def test_first_order_lag_bandwidth_is_one_over_two_pi_tau() -> None:
    tau = np.array([1e-3, 0.01, 0.1, 1.0, 25.0])
    N = tau.size
    A = (-1.0 / tau).reshape(N, 1, 1)
    B = np.ones((N, 1))
    C = (2.0 / tau).reshape(N, 1)  # DC gain 2
    m = batch_frequency_metrics(A, B, C, np.zeros(N), drop_db=HALF_POWER_DB)
    # one real pole: the modal path is exact up to a few rounding errors, so 1e-12 relative
    np.testing.assert_allclose(m.bandwidth_hz, 1.0 / (TWO_PI * tau), rtol=1e-12)
    np.testing.assert_allclose(m.upper_bandwidth_hz, m.bandwidth_hz, rtol=0)
    np.testing.assert_allclose(m.dc_gain, 2.0, rtol=1e-13)
    assert not m.has_peak.any() and not m.fallback.any()
    np.testing.assert_array_equal(m.peak_db, 0.0)
    assert np.isnan(m.peak_hz).all()
    # exactly −3 dB and −6 dB: |G|² = 10^(drop/10) gives ω τ = sqrt(10^(−drop/10) − 1)
    for drop in (-3.0, -6.0):
        m = batch_frequency_metrics(A, B, C, np.zeros(N), drop_db=drop)
        expected = np.sqrt(10.0 ** (-drop / 10.0) - 1.0) / (TWO_PI * tau)
        np.testing.assert_allclose(m.bandwidth_hz, expected, rtol=1e-12)


def test_second_order_peak_and_bandwidth_closed_forms() -> None:
    zeta = np.r_[np.linspace(0.02, 0.7, 35), np.linspace(0.72, 0.9, 10)]
    wn = TWO_PI * 3.0
    A, B, C, D = _second_order(zeta, wn)
    m = batch_frequency_metrics(A, B, C, D, drop_db=HALF_POWER_DB)
    assert not m.fallback.any()
    # half-power bandwidth ω_n·sqrt(1 − 2ζ² + sqrt(4ζ⁴ − 4ζ² + 2)); the certified Newton
    # refinement stops at a relative step of 1e-13 in ω², and the 2-state modal form is
    # accurate to ~1e-15, so 1e-11 relative leaves a wide margin
    bw = wn * np.sqrt(1 - 2 * zeta**2 + np.sqrt(4 * zeta**4 - 4 * zeta**2 + 2)) / TWO_PI
    np.testing.assert_allclose(m.bandwidth_hz, bw, rtol=1e-11)
    np.testing.assert_allclose(m.upper_bandwidth_hz, bw, rtol=1e-11)
    peaky = zeta < 1 / np.sqrt(2)
    np.testing.assert_array_equal(m.has_peak, peaky)
    # peak 20·log10(1/(2ζ sqrt(1 − ζ²))) at ω_n sqrt(1 − 2ζ²): same 1e-11 margin; for ζ = 0.7
    # the peak is only 1.7e-3 dB, so its level is checked absolutely (1e-10 dB)
    z = zeta[peaky]
    np.testing.assert_allclose(
        m.peak_db[peaky], 20 * np.log10(1 / (2 * z * np.sqrt(1 - z**2))), rtol=1e-11, atol=1e-10
    )
    np.testing.assert_allclose(m.peak_hz[peaky], wn * np.sqrt(1 - 2 * z**2) / TWO_PI, rtol=1e-11)
    np.testing.assert_array_equal(m.peak_db[~peaky], 0.0)
    assert np.isnan(m.peak_hz[~peaky]).all()
    # exactly −3 dB: v = u² solves (1 − v)² + 4ζ²v = 10^(0.3)
    m3 = batch_frequency_metrics(A, B, C, D)
    p = 1 - 2 * zeta**2
    v = p + np.sqrt(p**2 - 1 + 10**0.3)
    np.testing.assert_allclose(m3.bandwidth_hz, wn * np.sqrt(v) / TWO_PI, rtol=1e-11)


def test_feedthrough_below_and_above_the_line() -> None:
    # G = (0.5 s + 1)/(s + 1): DC 1, |G(∞)| = 0.5 below the −3 dB line; |G|² = (1 + ω²/4)/(1 + ω²)
    # crosses L² at ω² = (1 − L²)/(L² − 1/4), and stays below: upper = first bandwidth
    # G = (0.9 s + 1)/(s + 1): |G(∞)| = 0.9 above the line: no crossing, both bandwidths inf
    sys = [_tf_ss([0.5, 1.0], [1.0, 1.0]), _tf_ss([0.9, 1.0], [1.0, 1.0])]
    m = batch_frequency_metrics(*_stack(sys))
    L2 = 10 ** (-0.3)
    w = np.sqrt((1 - L2) / (L2 - 0.25))
    np.testing.assert_allclose(m.bandwidth_hz[0], w / TWO_PI, rtol=1e-12)  # one real pole
    np.testing.assert_allclose(m.upper_bandwidth_hz[0], w / TWO_PI, rtol=1e-12)
    assert np.isinf(m.bandwidth_hz[1]) and np.isinf(m.upper_bandwidth_hz[1])
    assert not m.has_peak.any()


def test_negative_dc_gain_uses_its_magnitude() -> None:
    import control

    A, B, C, D = _tf_ss([-1.5 * 400.0], [1.0, 2 * 0.3 * 20.0, 400.0])  # DC gain −1.5
    m = frequency_metrics(A, B, C, D)
    p = frequency_metrics(A, B, -C, -D)  # the same system with DC gain +1.5
    assert m.dc_gain == pytest.approx(-1.5, rel=1e-13)
    # |G| is identical, so every metric is identical to rounding (1e-13)
    for key in ("bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz"):
        assert getattr(m, key) == pytest.approx(getattr(p, key), rel=1e-13)
    # python-control compares against the signed DC gain: inf for −1.5, a value for +1.5 that
    # we match to its bisection tolerance (xtol 2e-12 rad/s at ~30 rad/s: 1e-10 relative)
    assert np.isinf(control.bandwidth(control.ss(A, B[:, None], C[None, :], D)))
    bw_pc = control.bandwidth(control.ss(A, B[:, None], -C[None, :], -D)) / TWO_PI
    assert m.bandwidth_hz == pytest.approx(bw_pc, rel=1e-10)


def test_monotone_responses_have_no_peak() -> None:
    systems = [
        _tf_ss([4.0], [1.0, 5.0, 4.0]),  # overdamped second order
        _tf_ss([1.0], [1.0, 2.0, 2.0, 1.0]),  # 3rd-order Butterworth (maximally flat)
        _tf_ss([1.0], [1.0, np.sqrt(2.0), 1.0]),  # 2nd-order Butterworth
        _tf_ss([10.0, 10.0], [1.0, 10.0]),  # lead 10(s + 1)/(s + 10): rises, no maximum
    ]
    m = [frequency_metrics(*s, drop_db=HALF_POWER_DB) for s in systems]
    for r in m:
        assert not r.has_peak and not r.fallback
        assert r.peak_db == 0.0 and np.isnan(r.peak_hz)
    # Butterworth: half power exactly at ω_c = 1 rad/s (1e-12: closed form, modal path)
    assert m[1].bandwidth_hz == pytest.approx(1.0 / TWO_PI, rel=1e-12)
    assert m[2].bandwidth_hz == pytest.approx(1.0 / TWO_PI, rel=1e-12)
    assert np.isinf(m[3].bandwidth_hz)  # rises from DC gain 1 to 10
    for r in m[:3]:
        assert r.upper_bandwidth_hz == r.bandwidth_hz


def test_resonance_rising_back_above_the_line() -> None:
    # 1/(s + 1) + 7.5/(s² + 0.2 s + 25): falls below −3 dB, resonates above it near 5 rad/s
    A, B, C, D = _tf_ss(
        np.polyadd(np.polymul([1.0], [1.0, 0.2, 25.0]), np.polymul([7.5], [1.0, 1.0])),
        np.polymul([1.0, 1.0], [1.0, 0.2, 25.0]),
    )
    m = frequency_metrics(A, B, C, D)
    assert m.upper_bandwidth_hz > 3 * m.bandwidth_hz and m.has_peak and not m.fallback
    assert m.bandwidth_hz < m.peak_hz < m.upper_bandwidth_hz
    line = abs(m.dc_gain) * 10 ** (-3 / 20)
    # both are crossings of the line (direct solves; 1e-12 relative: far below the ω-error
    # of 1e-9 the refinement is asked for, times a slope of order 1)
    for f in (m.bandwidth_hz, m.upper_bandwidth_hz):
        assert abs(_direct(A, B, C, D, TWO_PI * f)[0]) == pytest.approx(line, rel=1e-12)
    # above the upper bandwidth |G| stays below the line, checked densely
    w = TWO_PI * m.upper_bandwidth_hz * np.logspace(1e-9, 4, 20000)
    assert np.all(np.abs(_schur_response(A, B, C, D, w)) < line)
    ref = _reference_metrics(A, B, C, D)
    for key in ("bandwidth_hz", "upper_bandwidth_hz", "peak_hz", "peak_db"):
        assert getattr(m, key) == pytest.approx(ref[key], rel=1e-9)  # both certified/refined


def test_close_very_lightly_damped_modes_are_not_missed() -> None:
    # 1/(1 + s/2) + 0.05·ω₁²/(s² + 2ζω₁s + ω₁²) − 0.04·ω₂²/(…), ω₁ = 10, ω₂ = 10.4 rad/s,
    # ζ = 0.005: a resonance and an anti-resonance 4 % apart, each 0.5 % wide, near the line
    zeta, w1, w2 = 0.005, 10.0, 10.4
    blocks = [(w1, 0.05), (w2, -0.04)]
    n = 5
    Am = np.zeros((n, n))
    Bm = np.zeros(n)
    Cm = np.zeros(n)
    for k, (w, g) in enumerate(blocks):  # companion blocks scaled to entries of size ω
        i = 2 * k
        Am[i : i + 2, i : i + 2] = [[0.0, w], [-w, -2 * zeta * w]]
        Bm[i + 1] = 1.0
        Cm[i] = g * w
    Am[4, 4], Bm[4], Cm[4] = -2.0, 1.0, 2.0
    rng = np.random.default_rng(8)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A, B, C = Q @ Am @ Q.T, Q @ Bm, Cm @ Q.T
    for drop in (-3.0, -0.5):
        m = frequency_metrics(A, B, C, 0.0, drop_db=drop)
        ref = _reference_metrics(A, B, C, 0.0, drop_db=drop)
        assert not m.fallback and m.has_peak and ref["has_peak"]
        # independent refinements on the same response: 1e-9 relative
        for key in ("bandwidth_hz", "upper_bandwidth_hz", "peak_hz", "peak_db"):
            assert getattr(m, key) == pytest.approx(ref[key], rel=1e-9), (drop, key)


def test_zero_dc_gain() -> None:
    # s/((s + 1)(s + 2)): G(0) = 0, a maximum at ω = √2
    m = frequency_metrics(*_tf_ss([1.0, 0.0], [1.0, 3.0, 2.0]))
    assert abs(m.dc_gain) < 1e-14
    assert np.isnan(m.bandwidth_hz) and np.isnan(m.upper_bandwidth_hz)
    assert m.has_peak and np.isnan(m.peak_db)
    assert m.peak_hz == pytest.approx(np.sqrt(2.0) / TWO_PI, rel=1e-12)


# --------------------------------------------------------------------------------------------
# batches, unstable samples, fallback
# --------------------------------------------------------------------------------------------


def test_unstable_sample_leaves_the_others_unaffected() -> None:
    rng = np.random.default_rng(3)
    good = [_random_modal(rng, 6) for _ in range(4)]
    A_unst = good[1][0] + 50.0 * np.eye(6)  # shift every pole into the right half-plane
    marginal = np.zeros((6, 6))  # poles at the origin
    batch = [good[0], (A_unst, *good[1][1:]), good[2], (marginal, *good[1][1:]), good[3]]
    m = batch_frequency_metrics(*_stack(batch))
    np.testing.assert_array_equal(m.stable, [True, False, True, False, True])
    for i in (1, 3):
        assert np.isnan([m.bandwidth_hz[i], m.upper_bandwidth_hz[i], m.peak_db[i]]).all()
        assert np.isnan(m.peak_hz[i]) and not m.has_peak[i]
    assert m.max_real_pole[1] > 0 and m.max_real_pole[3] == 0.0
    alone = batch_frequency_metrics(*_stack([good[0], good[2], good[3]]))
    for key in ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz"):
        # same arithmetic up to padding of the modal sums with zero terms: 1e-13
        np.testing.assert_allclose(getattr(m, key)[[0, 2, 4]], getattr(alone, key), rtol=1e-13)


def test_defective_and_nearly_repeated_poles_use_the_robust_path() -> None:
    zeta = 0.2
    # (1/(s² + 2ζs + 1))²: a defective double pair; peak and −3 dB line from the closed forms
    sq = _tf_ss([1.0], np.polymul([1.0, 2 * zeta, 1.0], [1.0, 2 * zeta, 1.0]))
    # [[−1, 1], [0, −1 − δ]] with δ = 1e-10: eigenvector condition ~1e10; G ≈ 1/(s + 1)²
    near = (np.array([[-1.0, 1.0], [0.0, -1.0 - 1e-10]]), np.array([0.0, 1.0]), np.eye(2)[0], 0.0)
    m = batch_frequency_metrics(*_stack([sq]))
    assert m.fallback[0]
    peak2 = 20 * np.log10(1 / (2 * zeta * np.sqrt(1 - zeta**2)))
    p = 1 - 2 * zeta**2
    v = p + np.sqrt(p**2 - 1 + 10 ** (3 / 20))  # |G| = 1/P(ω²) = 10^(−3/20)
    # the robust path uses direct solves and brentq at xtol 1e-15: 1e-10 relative
    assert m.peak_db[0] == pytest.approx(2 * peak2, rel=1e-10)
    assert m.peak_hz[0] == pytest.approx(np.sqrt(p) / TWO_PI, rel=1e-10)
    assert m.bandwidth_hz[0] == pytest.approx(np.sqrt(v) / TWO_PI, rel=1e-10)
    n = frequency_metrics(*near)
    assert n.fallback and not n.has_peak
    # 1/(s + 1)(s + 1 + δ) differs from 1/(s + 1)² by ~δ relative: 1e-9
    assert n.bandwidth_hz == pytest.approx(np.sqrt(10 ** (3 / 20) - 1) / TWO_PI, rel=1e-9)


def test_robust_path_agrees_with_the_certified_path(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    A, B, C, D = _stack([_random_modal(rng, 7) for _ in range(6)])
    fast = batch_frequency_metrics(A, B, C, D)
    monkeypatch.setattr(stability, "MODAL_KAPPA_MAX", 0.0)  # every sample to the robust path
    slow = batch_frequency_metrics(A, B, C, D)
    assert slow.fallback.all() and not fast.fallback.any()
    np.testing.assert_array_equal(slow.has_peak, fast.has_peak)
    # two independent refinements (Newton on the modal model, brentq on direct solves):
    # observed 1e-13, 1e-10 asserted
    for key in ("bandwidth_hz", "upper_bandwidth_hz", "peak_hz"):
        np.testing.assert_allclose(getattr(slow, key), getattr(fast, key), rtol=1e-10)
    np.testing.assert_allclose(slow.peak_db, fast.peak_db, rtol=0, atol=1e-9)


def test_chunks_and_input_shapes_give_the_same_result() -> None:
    rng = np.random.default_rng(11)
    systems = [_random_modal(rng, 5) for _ in range(23)]
    A, B, C, D = _stack(systems)
    m1 = batch_frequency_metrics(A, B, C, D)
    m2 = batch_frequency_metrics(A, B[:, :, None], C[:, None, :], D[:, None], chunk=4)
    for key in FrequencyMetrics.__dataclass_fields__:
        # chunks change only the zero padding of the modal sums and the grid's column order
        np.testing.assert_allclose(getattr(m1, key), getattr(m2, key), rtol=1e-12)
    one = frequency_metrics(*systems[7])
    for key in ("bandwidth_hz", "upper_bandwidth_hz", "peak_db", "dc_gain"):
        assert getattr(one, key) == pytest.approx(getattr(m1, key)[7], rel=1e-12)
    assert len(m1) == 23
    empty = batch_frequency_metrics(
        np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    )
    assert len(empty) == 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"A": np.zeros((2, 3, 4))}, "A"),
        ({"A": np.zeros((3, 3))}, "A"),
        ({"A": np.full((2, 3, 3), np.nan)}, "A"),
        ({"A": np.zeros((2, 3, 3), dtype=complex)}, "A"),
        ({"B": np.zeros((2, 4))}, "B"),
        ({"B": np.full((2, 3), np.inf)}, "B"),
        ({"C": np.zeros((2, 3, 1))}, "C"),
        ({"C": np.ones((1, 3))}, "C"),
        ({"D": np.zeros(3)}, "D"),
        ({"D": np.array([0.0, np.nan])}, "D"),
        ({"drop_db": 0.0}, "drop_db"),
        ({"drop_db": np.nan}, "drop_db"),
        ({"chunk": 0}, "chunk"),
    ],
)
def test_invalid_arguments_raise_naming_them(kwargs: dict, name: str) -> None:
    args = {
        "A": -np.eye(3)[None].repeat(2, axis=0),
        "B": np.ones((2, 3)),
        "C": np.ones((2, 3)),
        "D": np.zeros(2),
    }
    opts = {k: kwargs.pop(k) for k in ("drop_db", "chunk") if k in kwargs}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        batch_frequency_metrics(args["A"], args["B"], args["C"], args["D"], **opts)


# --------------------------------------------------------------------------------------------
# random systems against the independent reference
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_random_lightly_damped_systems_match_the_reference() -> None:
    import control

    rng = np.random.default_rng(2024)
    systems = [_random_modal(rng, int(rng.integers(5, 10))) for _ in range(200)]
    for n in range(5, 10):
        idx = [i for i, s in enumerate(systems) if s[0].shape[0] == n]
        m = batch_frequency_metrics(*_stack([systems[i] for i in idx]))
        assert not m.fallback.any() and m.stable.all()
        for j, i in enumerate(idx):
            A, B, C, D = systems[i]
            # the reference's grid evaluator agrees with python-control on 400 points
            w = np.logspace(-1, 3, 400)
            pc = control.frequency_response(control.ss(A, B[:, None], C[None, :], D), w)
            g_pc = np.asarray(pc.complex).ravel()
            np.testing.assert_allclose(_schur_response(A, B, C, D, w), g_pc, rtol=1e-9)
            ref = _reference_metrics(A, B, C, D)
            assert m.has_peak[j] == ref["has_peak"]
            # asked for: 1e-6 relative (observed ~1e-11; both sides refine to ~1e-13, the rest
            # is the eigen-decomposition's error on these κ ≤ e² realisations)
            for key in ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_hz"):
                got, want = getattr(m, key)[j], ref[key]
                if np.isinf(want):
                    assert np.isinf(got), (i, key)
                else:
                    assert got == pytest.approx(want, rel=1e-6), (i, key)
            # 1e-6 relative in |G| is 8.7e-6 dB
            assert m.peak_db[j] == pytest.approx(ref["peak_db"], abs=1e-5), i
