"""Frequency- and time-domain metrics of one continuous-time SISO state-space system.

The exact reference of every batched evaluator: ``A`` (n×n), ``B``, ``C`` and a scalar ``D``
as numpy arrays, ``G(s) = C (sI − A)⁻¹ B + D``; pure functions, frequencies returned in Hz,
unstable closed loops give ``nan``, invalid input a :class:`ValueError`. Conventions and the
numerical method (modal or Schur evaluation, adaptive grid, Hamiltonian crossings):
``docs/metrics.md``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ParamSpec, TypeVar

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from swashlab.design.analysis import stability
from swashlab.design.analysis.stability import STABILITY_RTOL
from swashlab.design.analysis.threads import one_blas_thread

__all__ = [
    "STABILITY_RTOL",
    "LoopMargins",
    "Peak",
    "PoleData",
    "StepMetrics",
    "bandwidth_hz",
    "dc_gain",
    "frequency_response",
    "is_stable",
    "loop_margins",
    "phase_deg",
    "phase_lag_deg",
    "poles",
    "resonant_peak",
    "step_metrics",
    "upper_bandwidth_hz",
]

_TWO_PI = 2.0 * math.pi
_GRID_PER_DECADE = 20
_FEATURE_K = (-4.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
_FLAT_RTOL = 1e-10  # |G| variations below this are rounding noise, not extrema
_PROMINENCE_RTOL = 1e-9  # a local maximum must exceed its neighbouring minima by this
_ROOT_RTOL = 1e-14  # brentq relative tolerance (≥ 4 eps as scipy requires)
_ON_LINE_RTOL = 1e-11  # |G|²/γ² - 1 (or Im L/|L|) this small is "on the line": no sign


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Peak:
    """The resonant peak of ``|G(jω)|``.

    Attributes
    ----------
    magnitude_db : float
        ``20 log10(|G(jω_p)| / |G(0)|)`` in dB at the largest local maximum; may be negative
        (a resonance bump below the DC level).  When ``exists`` is False it is
        ``20 log10(sup_ω |G| / |G(0)|)``, i.e. 0.0 for a monotone non-increasing ``|G|`` (the
        supremum is the DC value) or ``20 log10(|D|/|G(0)|) > 0`` if ``|G|`` rises to its
        high-frequency value ``|D|``.  nan if ``G(0)`` is 0 or infinite, or if the system was
        rejected as unstable.
    frequency_hz : float
        Frequency of the peak in Hz.  When ``exists`` is False: nan if the supremum is at DC,
        ``inf`` if it is approached as ω → ∞.
    exists : bool
        True iff ``|G(jω)|`` has a (strict, numerically significant) local maximum at some finite
        ω > 0.
    magnitude : float
        The absolute peak value ``|G(jω_p)|`` (same unit as ``G``); still defined when
        ``magnitude_db`` is nan because ``G(0)`` is 0 or infinite (open loops with integrators).
    """

    magnitude_db: float
    frequency_hz: float
    exists: bool
    magnitude: float = math.nan


@dataclass(frozen=True)
class LoopMargins:
    """Classical stability margins of a loop transfer function ``L`` (negative feedback)."""

    gain_margin: float
    """``1/|L(jω_pc)|`` at the phase crossover whose margin is closest to 1 in log scale (the
    python-control convention); ``inf`` if there is no phase crossover.
    """
    gain_margin_db: float
    """``20 log10(gain_margin)`` in dB."""
    phase_margin_deg: float
    """``mod(∠L(jω_gc), 360°) - 180°`` in degrees, in [-180, 180), at the gain crossover with the
    smallest ``|PM|``; ``inf`` if ``|L|`` never crosses 1.
    """
    phase_crossover_hz: float
    """The phase crossover (``∠L = -180°``) of ``gain_margin`` in Hz; nan if none."""
    gain_crossover_hz: float
    """The gain crossover (``|L| = 1``) of ``phase_margin_deg`` in Hz; nan if none."""
    stability_margin: float
    """``inf_ω |1 + L(jω)|`` (the inverse of the sensitivity peak M_s), over ω ≥ 0 including the
    limits ω → 0 and ω → ∞.
    """
    stability_margin_hz: float
    """Where ``stability_margin`` is attained, in Hz (0.0 or ``inf`` at the limits)."""
    phase_crossovers_hz: tuple[float, ...]
    """All phase crossovers in Hz, ascending (DC included if ``L(0) < 0``)."""
    gain_crossovers_hz: tuple[float, ...]
    """All gain crossovers in Hz, ascending."""


@dataclass(frozen=True, eq=False)
class PoleData:
    """Poles of ``A`` with their natural frequencies and damping ratios.

    Attributes
    ----------
    values : ndarray of complex
        Eigenvalues of ``A`` in rad/s, sorted by natural frequency, then imaginary part.
    natural_frequency_hz : ndarray of float
        ``|λ| / 2π`` in Hz.
    damping_ratio : ndarray of float
        ``-Re λ / |λ|`` (1 for a stable real pole, negative for unstable poles, nan for λ = 0).
    """

    values: NDArray[np.complex128]
    natural_frequency_hz: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step response metrics, all relative to the final value ``G(0)`` (sign-aware).

    Attributes
    ----------
    rise_time_s : float
        Time from first reaching 10 % to first reaching 90 % of the final value, in s.
    settling_time_s : float
        Last time the response is outside the ±2 % band around the final value, in s
        (0.0 if it never leaves the band).
    overshoot_pct : float
        ``100·(max_t y(t)·sgn - |y_f|)/|y_f|`` in %, 0.0 if the response never exceeds the final
        value.
    undershoot_pct : float
        ``100·max(0, -min_t y(t)·sgn)/|y_f|`` in %: how far the response goes the wrong way
        (non-minimum-phase systems).
    peak_time_s : float
        Time of the overshoot peak in s; ``inf`` if there is no overshoot (the supremum is the
        final value, approached as t → ∞).
    peak_value : float
        ``y`` at ``peak_time_s`` (signed); the final value if there is no overshoot.
    final_value : float
        ``y_f = G(0)``.
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    undershoot_pct: float
    peak_time_s: float
    peak_value: float
    final_value: float


_NAN_PEAK = Peak(magnitude_db=math.nan, frequency_hz=math.nan, exists=False)


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _quiet(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``fn`` with numpy floating-point warnings off (a fresh, thread-safe errstate per call)
    and BLAS on one thread (:func:`~swashlab.design.analysis.threads.one_blas_thread`).

    inf/nan from poles on the imaginary axis or 0/0 limits are handled explicitly."""

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with np.errstate(all="ignore"), one_blas_thread():
            return fn(*args, **kwargs)

    return wrapper


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def _real_array(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be real, got a complex array")
    try:
        arr = arr.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {x!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite entries (nan or inf): {arr.tolist()}")
    return arr


def _check_a(A: ArrayLike) -> NDArray[np.float64]:
    a = _real_array(A, "A")
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"A must be a square 2-D array, got shape {a.shape}")
    return a


def _check_system(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    a = _check_a(A)
    n = a.shape[0]
    b = _real_array(B, "B")
    c = _real_array(C, "C")
    d = _real_array(D, "D")
    if not (b.shape in ((n,), (n, 1)) or (n == 1 and b.ndim == 0)):
        raise ValueError(f"B must have shape ({n},) or ({n}, 1) for a {n}-state A, got {b.shape}")
    if not (c.shape in ((n,), (1, n)) or (n == 1 and c.ndim == 0)):
        raise ValueError(f"C must have shape ({n},) or (1, {n}) for a {n}-state A, got {c.shape}")
    if d.size != 1 or d.ndim > 2:
        raise ValueError(f"D must be a scalar (SISO), got shape {d.shape}")
    return a, b.reshape(n), c.reshape(n), float(d.reshape(()))


# --------------------------------------------------------------------------------------------
# the prepared system
# --------------------------------------------------------------------------------------------


class _System:
    """A validated system with its eigen-decomposition and fast evaluators of G(jω)."""

    def __init__(
        self, a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], d: float
    ) -> None:
        self.a, self.b, self.c, self.d = a, b, c, d
        self.n = n = a.shape[0]
        self.norm_a = float(np.linalg.norm(a)) if n else 0.0
        self.norm_bc = float(np.linalg.norm(b) * np.linalg.norm(c))
        self.eye = np.eye(n)
        self.bc = b.astype(complex)
        self._features: NDArray[np.float64] | None = None
        if n == 0:
            self.lam = np.zeros(0, complex)
            self.res = np.zeros(0, complex)
            self.modal = True
            self.cond_v = 1.0
            self.v = np.zeros((0, 0), complex)
        else:
            lam, v = np.linalg.eig(a)
            self.lam = lam.astype(complex)
            self.v = v.astype(complex)
            self.cond_v = stability.condition_number(v)
            self.modal = bool(np.isfinite(self.cond_v) and self.cond_v <= stability.EXACT_KAPPA_MAX)
            if self.modal:
                self.res = (c @ v) * np.linalg.solve(v, b.astype(complex))
            else:  # complex Schur form A = Z T Z^H: back substitution, backward stable
                t, z = sla.schur(a.astype(complex), output="complex")
                self.schur_t = t
                self.schur_b = z.conj().T @ b
                self.schur_c = c @ z
        self.rho = float(np.max(np.abs(self.lam))) if n else 0.0
        self._zeros: NDArray[np.complex128] | None = None
        self._origin: _Origin | None = None

    # -- properties ------------------------------------------------------------------------
    def stable(self, rtol: float = STABILITY_RTOL) -> bool:
        return bool(stability.stable_poles(self.lam, rtol))

    @property
    def dc(self) -> float:
        return self.origin.dc

    @property
    def origin(self) -> _Origin:
        if self._origin is None:
            self._origin = _origin_analysis(self)
        return self._origin

    @property
    def zeros(self) -> NDArray[np.complex128]:
        """Finite transmission (invariant) zeros from the Rosenbrock pencil."""
        if self._zeros is None:
            n = self.n
            if n == 0:
                self._zeros = np.zeros(0, complex)
            else:
                m = np.zeros((n + 1, n + 1))
                m[:n, :n] = self.a
                m[:n, n] = self.b
                m[n, :n] = self.c
                m[n, n] = self.d
                e = np.zeros((n + 1, n + 1))
                e[:n, :n] = self.eye
                with np.errstate(all="ignore"):
                    alpha, beta = sla.eigvals(m, e, homogeneous_eigvals=True)
                    big = 1e8 * max(self.rho, self.norm_a, 1.0)
                    ok = np.abs(beta) * big > np.abs(alpha)
                    z = alpha[ok] / beta[ok]
                self._zeros = z[np.isfinite(z)].astype(complex)
        return self._zeros

    # -- evaluation (callers silence floating-point warnings: poles on the axis give inf) ----
    def g(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """G(jω) for a 1-D array of ω in rad/s."""
        s = 1j * w
        if self.modal:
            return self.d + (self.res / (s[:, None] - self.lam)).sum(axis=1)
        return self.schur_c @ self._tri_solve(s, self.schur_b) + self.d

    def _tri_solve(self, s: NDArray[np.complex128], rhs: NDArray[np.complex128]) -> NDArray:
        """Solve (s_k I - T) x_k = rhs_k for all k (rhs (n,) or (n, m)); returns (n, m)."""
        t = self.schur_t
        n = self.n
        x = np.empty((n, len(s)), complex)
        for i in range(n - 1, -1, -1):
            acc = rhs[i] + t[i, i + 1 :] @ x[i + 1 :]
            x[i] = acc / (s - t[i, i])
        return x

    def g_and_dg(
        self, w: NDArray[np.float64]
    ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """G(jω) and dG(jω)/dω (per rad/s) for a 1-D array of ω in rad/s."""
        s = 1j * w
        if self.modal:
            q = 1.0 / (s[:, None] - self.lam)
            rq = self.res * q
            return self.d + rq.sum(axis=1), -1j * (rq * q).sum(axis=1)
        x = self._tri_solve(s, self.schur_b)
        y = self._tri_solve(s, x)
        return self.schur_c @ x + self.d, -1j * (self.schur_c @ y)

    def g1(self, w: float) -> complex:
        """G(jω) at one ω (rad/s); the scalar path used inside root finding."""
        if self.modal:
            return complex(self.d + self.res @ (1.0 / (1j * w - self.lam)))
        return complex(self.c @ np.linalg.solve(1j * w * self.eye - self.a, self.bc) + self.d)

    def dphi1(self, w: float, off: float = 0.0) -> float:
        """d|G(jω) + off|²/dω at one ω (rad/s)."""
        if self.modal:
            q = 1.0 / (1j * w - self.lam)
            rq = self.res * q
            h = self.d + off + rq.sum()
            dg = -1j * (rq @ q)
        else:
            m = 1j * w * self.eye - self.a
            x = np.linalg.solve(m, self.bc)
            h = self.c @ x + self.d + off
            dg = -1j * (self.c @ np.linalg.solve(m, x))
        return float(2.0 * (h.conjugate() * dg).real)

    # -- grids -----------------------------------------------------------------------------
    def features(self) -> NDArray[np.float64]:
        """Characteristic frequencies (rad/s) of the poles and zeros, see docs/metrics.md."""
        if self._features is None:
            self._features = self._compute_features()
        return self._features

    def _compute_features(self) -> NDArray[np.float64]:
        # poles/zeros at the origin (integrators, computed as O(eps^(1/k))) are not features
        org = self.origin
        lam = self.lam[np.abs(self.lam) > org.pole_tol]
        zer = self.zeros[np.abs(self.zeros) > org.zero_tol]
        roots = np.concatenate([lam, zer])
        mags = np.abs(roots)
        if roots.size == 0:
            return np.zeros(0)
        a = np.abs(roots.real)
        b = np.abs(roots.imag)
        pts = [mags]
        osc = b > 1e-12 * mags
        if np.any(osc):
            k = np.asarray(_FEATURE_K)
            pts.append((b[osc][:, None] + k * np.maximum(a[osc], 1e-9 * b[osc])[:, None]).ravel())
        p = np.concatenate(pts)
        return p[p > 0]

    def grid(self, extra: NDArray[np.float64], w_top: float | None = None) -> NDArray[np.float64]:
        """Sorted ω > 0 grid: log grid + features + extra points, capped at ``w_top``."""
        feat = self.features()
        ref = np.concatenate([feat, extra[extra > 0]])
        if ref.size:
            lo, hi = 1e-4 * float(ref.min()), 1e4 * float(ref.max())
        else:
            lo, hi = 1e-4, 1e4
        if w_top is not None:  # a rigorous upper bound of the roots sought: grid up to it
            hi = w_top
            lo = min(lo, 1e-4 * w_top)
        if not hi > lo:
            lo = 1e-8 * hi
        decades = max(math.log10(hi / lo), 1.0)
        log_grid = np.geomspace(lo, hi, math.ceil(decades * _GRID_PER_DECADE) + 1)
        w = np.concatenate([log_grid, feat, extra])
        w = w[np.isfinite(w) & (w > 0)]
        if w_top is not None:
            w = w[w <= w_top]
        return np.unique(w)

    # -- algebraic candidates -------------------------------------------------------------
    def level_candidates(self, level: float) -> NDArray[np.float64]:
        """ω > 0 with |G(jω)| = level: imaginary eigenvalues of the Hamiltonian of G~G - level²."""
        n, d = self.n, self.d
        r = d * d - level * level
        if n == 0 or abs(r) <= 1e-12 * level * level:
            return np.zeros(0)
        bc = np.outer(self.b, self.c)
        h = np.empty((2 * n, 2 * n))
        h[:n, :n] = self.a - (d / r) * bc
        h[:n, n:] = -np.outer(self.b, self.b) / r
        h[n:, :n] = (level * level / r) * np.outer(self.c, self.c)
        h[n:, n:] = -self.a.T + (d / r) * bc.T
        return _imag_axis(np.linalg.eigvals(h), self.rho)

    def phase_crossing_candidates(self) -> NDArray[np.float64]:
        """ω > 0 with Im L(jω) = 0: imaginary-axis zeros of L(s) - L(-s)."""
        n = self.n
        if n == 0:
            return np.zeros(0)
        m = np.zeros((2 * n + 1, 2 * n + 1))
        m[:n, :n] = self.a
        m[n : 2 * n, n : 2 * n] = -self.a
        m[:n, 2 * n] = self.b
        m[n : 2 * n, 2 * n] = self.b
        m[2 * n, :n] = self.c
        m[2 * n, n : 2 * n] = self.c
        e = np.zeros_like(m)
        e[: 2 * n, : 2 * n] = np.eye(2 * n)
        with np.errstate(all="ignore"):
            alpha, beta = sla.eigvals(m, e, homogeneous_eigvals=True)
            ok = np.abs(beta) * 1e8 * max(self.rho, self.norm_a, 1.0) > np.abs(alpha)
            z = alpha[ok] / beta[ok]
        return _imag_axis(z[np.isfinite(z)], self.rho)


def _imag_axis(mu: NDArray[np.complex128], scale: float) -> NDArray[np.float64]:
    """Imaginary parts (> 0) of the numbers in ``mu`` lying (nearly) on the imaginary axis."""
    sel = (mu.imag > 0) & (np.abs(mu.real) <= 1e-4 * np.abs(mu) + 1e-14 * scale)
    w = mu.imag[sel]
    return np.unique(np.concatenate([w, w * (1 - 1e-6), w * (1 + 1e-6)]))


def _nan_to_zero(v: float) -> float:
    """A derivative that is nan sits on a pole of the imaginary axis: an (infinite) extremum."""
    return 0.0 if math.isnan(v) else v


def _root(f: Callable[[float], float], lo: float, hi: float) -> float:
    """Root of ``f`` in [lo, hi] by brentq to ≈1e-14 relative.

    The bracket comes from a vectorised evaluation; the scalar ``f`` may round differently at a
    point where the function is ~0, so if the endpoint signs agree the better endpoint is taken.
    """
    fa, fb = f(lo), f(hi)
    if fa == 0.0:
        return lo
    if fb == 0.0:
        return hi
    if (fa > 0.0) == (fb > 0.0) or not (math.isfinite(fa) or math.isfinite(fb)):
        return lo if abs(fa) <= abs(fb) else hi
    xtol = 1e-15 * max(abs(hi), 1e-300)
    return float(brentq(f, lo, hi, xtol=xtol, rtol=_ROOT_RTOL, maxiter=200))


# --------------------------------------------------------------------------------------------
# DC gain
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Origin:
    """Behaviour of G at s → 0+: G(0) (extended), and G ≈ K s^order with sgn(K)."""

    dc: float
    order: int
    sign: float
    pole_tol: float  # eigenvalues with |λ| ≤ this are poles at the origin
    zero_tol: float  # zeros with |z| ≤ this are zeros at the origin


def _origin_analysis(sys: _System) -> _Origin:
    n, a, b, c, d = sys.n, sys.a, sys.b, sys.c, sys.d
    if n == 0:
        return _Origin(d, 0, math.copysign(1.0, d), 0.0, 0.0)
    # Work on the balanced realisation (D⁻¹AD, D⁻¹B, CD): its norm is the honest scale of A.
    ab, tb = sla.matrix_balance(a, permute=False)
    sc = np.diag(tb)
    bb, cb = b / sc, c * sc
    scale = float(np.linalg.norm(ab))
    zero_tol = 1e-6 * scale
    mags = np.abs(sys.lam)
    for tier in (1e-8, 1e-6, 1e-4):  # Jordan chains at 0 are computed as ~eps^(1/k)·‖A‖
        tol = tier * scale
        if not np.any(mags <= tol):
            continue
        t, z, k = sla.schur(
            ab, output="real", sort=lambda re, im, tol=tol: math.hypot(re, im) <= tol
        )
        t11 = t[:k, :k]
        norm11 = float(np.linalg.norm(t11))
        nil = float(np.linalg.norm(np.linalg.matrix_power(t11, k)))
        if nil <= 1e-8 * scale * norm11 ** (k - 1):  # the cluster really sits at the origin
            dc, order, sign = _dc_gain_singular(t, z, k, bb, cb, d, scale)
            return _Origin(dc, order, sign, tol, zero_tol)
    # nonsingular A: Taylor coefficients G(s) = t0 + Σ_j t_j s^j, t_j = -C A^{-(j+1)} B
    lu = sla.lu_factor(a)
    v = sla.lu_solve(lu, b)
    t0 = float(d - c @ v)
    ref0 = abs(d) + float(np.linalg.norm(c) * np.linalg.norm(v))
    if abs(t0) > 1e-12 * ref0:
        return _Origin(t0, 0, math.copysign(1.0, t0), 0.0, zero_tol)
    for j in range(1, n + 1):  # zeros at the origin: G(0) = 0, find the first nonzero term
        v = sla.lu_solve(lu, v)
        tj = -float(c @ v)
        if abs(tj) > 1e-8 * float(np.linalg.norm(c) * np.linalg.norm(v)):
            return _Origin(0.0, j, math.copysign(1.0, tj), 0.0, zero_tol)
    return _Origin(0.0, 0, 1.0, 0.0, zero_tol)  # G ≡ 0


def _dc_gain_singular(
    t: NDArray[np.float64],
    z: NDArray[np.float64],
    k: int,
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    d: float,
    scale: float,
) -> tuple[float, int, float]:
    """(lim_{s→0+} G(s), order, sign) when the leading k×k block of ``t = zᵀAz`` is nilpotent."""
    n = t.shape[0]
    bt, ct = z.T @ b, c @ z
    if k < n:
        t11, t12, t22 = t[:k, :k], t[:k, k:], t[k:, k:]
        x = sla.solve_sylvester(t11, -t22, -t12)  # W = [[I, X], [0, I]] block-diagonalises T
        b1 = bt[:k] - x @ bt[k:]
        b2 = bt[k:]
        c1 = ct[:k]
        c2 = ct[:k] @ x + ct[k:]
        g_rest = d - float(c2 @ np.linalg.solve(t22, b2))
    else:
        t11, b1, c1, g_rest = t, bt, ct, d
    # Laurent coefficients m_j = c1 T11^j b1 of the nilpotent part: G = g_rest + Σ m_j/s^(j+1)
    ref = float(np.linalg.norm(b) * np.linalg.norm(c))
    step = max(float(np.linalg.norm(t11)), 1e-4 * scale)
    v = b1.copy()
    top, jtop = 0.0, -1
    for j in range(k):
        mj = float(c1 @ v)
        if abs(mj) > 1e-8 * ref * step**j:
            top, jtop = mj, j
        v = t11 @ v
    if jtop < 0:  # the poles at the origin are cancelled: finite limit
        g0 = float(g_rest)
        return g0, 0, math.copysign(1.0, g0)
    # the highest-order significant term m_j/s^(j+1) dominates as s → 0+
    return math.copysign(math.inf, top), -(jtop + 1), math.copysign(1.0, top)


@_quiet
def dc_gain(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike) -> float:
    """DC gain ``G(0) = D - C A^{-1} B`` (signed).

    Parameters
    ----------
    A, B, C, D : array_like
        The state space: A (n×n), B (n,) or (n, 1), C (n,) or (1, n), D scalar.  ``n = 0`` (a
        pure gain) is allowed.

    Returns
    -------
    float
        ``G(0)``.  If ``A`` has eigenvalues at the origin (integrators, possibly cancelled) the
        exact limit ``lim_{s→0+} G(s)`` is returned: finite when the poles at the origin are
        uncontrollable/unobservable (cancelled), else ``±inf`` with the sign of ``G(s)`` for
        small real ``s > 0`` (``K/s`` gives ``+inf`` for ``K > 0``).  Never nan for valid input.

    Notes
    -----
    On the balanced realisation (scale ``σ = ‖A_bal‖_F``), eigenvalues with ``|λ| ≤ τσ`` are
    tried as poles at the origin for ``τ = 1e-8, 1e-6, 1e-4`` (a Jordan chain of length k at 0
    is computed as ``~eps^(1/k)σ``); they are accepted if their ordered-Schur block ``T11`` is
    numerically nilpotent (``‖T11^k‖ ≤ 1e-8 σ ‖T11‖^(k-1)``), which rejects genuine slow poles.
    That block is decoupled by a Sylvester equation and the Laurent coefficients
    ``C1 T11^j B1`` decide: all below 1e-8 relative → cancelled (finite limit), else ±inf.

    Raises
    ------
    ValueError
        On shape mismatch or complex / non-finite entries.

    Examples
    --------
    >>> dc_gain([[-2.0]], [1.0], [-3.0], 0.0)
    -1.5
    >>> dc_gain([[0.0]], [1.0], [2.0], 0.0)
    inf
    """
    return _System(*_check_system(A, B, C, D)).dc


@_quiet
def frequency_response(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, frequency_hz: ArrayLike
) -> NDArray[np.complex128]:
    """Complex frequency response ``G(j2πf)`` for frequencies ``f`` in Hz (any shape).

    Exact evaluation (modal or Schur form, see docs/metrics.md).  At a pole on the
    imaginary axis the result is ``inf``/``nan``.
    """
    sys = _System(*_check_system(A, B, C, D))
    f = _real_array(frequency_hz, "frequency_hz")
    return sys.g(_TWO_PI * f.ravel()).reshape(f.shape)


# --------------------------------------------------------------------------------------------
# level crossings and bandwidth
# --------------------------------------------------------------------------------------------


def _crossings(sys: _System, level: float) -> tuple[list[float], list[int]]:
    """All sign-changing crossings ω > 0 (rad/s) of ``|G(jω)| = level``, with direction.

    Direction −1: |G| goes from above to below the level as ω increases; +1 the reverse.  The DC
    value ``sys.dc`` is used at ω = 0, so a crossing below the first grid point is found too.
    """
    gap = abs(abs(sys.d) - level)
    if gap > 1e-12 * level:
        w_top = sys.norm_a + sys.norm_bc / gap  # rigorous: no crossing above (docs/metrics.md)
    else:  # |D| == level: the bound is void; 1e6× the fastest dynamics (documented)
        w_top = 1e6 * max(sys.rho, float(np.max(np.abs(sys.zeros), initial=0.0)), 1.0)
    cand = sys.level_candidates(level)
    w = sys.grid(cand, w_top=max(w_top, 1e-300))
    level2 = level * level

    dc = sys.dc
    f0 = abs(dc) ** 2 / level2 - 1.0 if math.isfinite(dc) else math.inf

    def f(x: float) -> float:
        if x == 0.0:
            return f0
        v = abs(sys.g1(x)) ** 2 / level2 - 1.0
        return math.inf if math.isnan(v) else v

    vals = np.abs(sys.g(w)) ** 2 / level2 - 1.0
    vals[np.isnan(vals)] = np.inf
    if math.isfinite(f0):
        w = np.concatenate([[0.0], w])
        vals = np.concatenate([[f0], vals])
    # points within rounding of the line (|f| ≤ 1e-11; evaluation error ≲ cond(V)·eps ≤ 2e-12)
    # carry no sign: an all-pass |G| ≡ level, or the flat start of |G| ≈ |G(0)| = level, must
    # not produce a crossing at every rounding flip
    keep = np.abs(vals) > _ON_LINE_RTOL
    w, vals = w[keep], vals[keep]
    above = vals > 0.0
    idx = np.nonzero(above[:-1] != above[1:])[0]
    roots: list[float] = []
    dirs: list[int] = []
    for i in idx:
        lo, hi = float(w[i]), float(w[i + 1])
        if np.isfinite(vals[i]) and np.isfinite(vals[i + 1]):
            roots.append(_root(f, lo, hi))
        else:  # next to a pole on the axis (|G| = inf): the crossing is near it, take the middle
            roots.append(0.5 * (lo + hi))
        dirs.append(-1 if above[i] else 1)
    return roots, dirs


def _check_drop(drop_db: float) -> float:
    drop = float(drop_db)
    if not math.isfinite(drop) or drop >= 0.0:
        raise ValueError(f"drop_db must be a finite negative number of dB, got {drop_db!r}")
    return drop


@_quiet
def _bandwidths(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, drop_db: float, require_stable: bool
) -> tuple[float, float]:
    drop = _check_drop(drop_db)
    sys = _System(*_check_system(A, B, C, D))
    if require_stable and not sys.stable():
        return math.nan, math.nan
    dc = sys.dc
    if dc == 0.0 or not math.isfinite(dc):
        return math.nan, math.nan
    level = abs(dc) * 10.0 ** (drop / 20.0)
    roots, dirs = _crossings(sys, level)
    down = [r for r, s in zip(roots, dirs, strict=True) if s < 0]
    first = down[0] / _TWO_PI if down else math.inf
    if abs(sys.d) >= level or not roots:
        upper = math.inf
    else:
        upper = roots[-1] / _TWO_PI
    return first, upper


def bandwidth_hz(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    drop_db: float = -3.0,
    *,
    require_stable: bool = True,
) -> float:
    """Bandwidth in Hz: the first frequency where ``|G(jω)|`` drops below ``|G(0)|·10^(drop/20)``.

    This is MATLAB's ``bandwidth()`` definition, but with ``|G(0)|`` so that a negative DC gain
    works (``control.bandwidth`` compares with the *signed* DC gain and returns ``inf`` for it).

    Parameters
    ----------
    A, B, C, D : array_like
        The state space (see :func:`dc_gain`).
    drop_db : float, optional
        The drop in dB, strictly negative (default -3.0).
    require_stable : bool, optional
        If True (default) an unstable or marginally stable system (see :func:`is_stable`)
        returns nan: its frequency response has no steady-state meaning.

    Returns
    -------
    float
        The bandwidth in Hz, located to ≈1e-13 relative.  ``inf`` if ``|G|`` never drops below
        the line (e.g. ``|D| ≥`` the line and no dip); nan if ``G(0)`` is 0 or infinite
        (integrator: use :func:`loop_margins` for open loops), or if the system is unstable and
        ``require_stable``.  A *tangency* (|G| touching the line without going below) is not a
        drop.

    Raises
    ------
    ValueError
        If ``drop_db`` is not a finite negative number, or on invalid A, B, C, D.

    Notes
    -----
    The crossings of ``|G(jω)| = γ`` are the imaginary-axis eigenvalues of a 2n×2n Hamiltonian
    matrix (exact, finds all of them); these candidates are merged into the adaptive grid of the
    docs/metrics.md, sign changes of ``|G|²/γ² - 1`` (exact state-space evaluation, the DC value
    at ω = 0) are bracketed and refined with ``brentq``.  The polynomial alternative
    ``|N(jω)|² - γ²|D(jω)|²`` was rejected: forming the polynomials from a state space with poles
    from 0.5 to 2000 rad/s loses many digits.  Grid values within 1e-11 of the line carry no sign
    (rounding), and the grid ends at the rigorous bound of docs/metrics.md.

    A ``|D| = γ`` (no such bound) grid ends at 1e6× the fastest pole or zero.

    Examples
    --------
    -1.5·10/(s + 10): |G| = 1.5·10^(-3/20) at ω = 10·sqrt(10^0.3 - 1) rad/s

    >>> import math
    >>> round(bandwidth_hz([[-10.0]], [10.0], [-1.5], 0.0) * 2 * math.pi, 6)
    9.976283
    """
    return _bandwidths(A, B, C, D, drop_db, require_stable)[0]


def upper_bandwidth_hz(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    drop_db: float = -3.0,  # dB re |G(0)|, negative
    *,
    require_stable: bool = True,
) -> float:
    """Upper edge in Hz of the range where ``|G|`` is above the ``drop_db`` line.

    The highest frequency at which ``|G(jω)|`` crosses ``|G(0)|·10^(drop/20)``: above it ``|G|``
    stays below the line for good.  This is the thesis's "frequency range above -3 dB" when a
    resonance peak crosses back above the line after a first drop; it equals
    :func:`bandwidth_hz` when ``|G|`` crosses only once. The parameters are those of
    :func:`bandwidth_hz`.

    Returns
    -------
    float
        The frequency in Hz (≈1e-13 relative).  ``inf`` if ``|G|`` does not end below the line
        at high frequency, i.e. ``|D| ≥ |G(0)|·10^(drop/20)``; nan in the cases listed in
        :func:`bandwidth_hz`.

    Raises
    ------
    ValueError
        As :func:`bandwidth_hz`.
    """
    return _bandwidths(A, B, C, D, drop_db, require_stable)[1]


# --------------------------------------------------------------------------------------------
# resonant peak
# --------------------------------------------------------------------------------------------


def _stationary(sys: _System, w: NDArray[np.float64], kind: str) -> list[tuple[float, float, int]]:
    """Stationary points of ``|H(jω)|²`` on (w[0], w[-1]), H = G (kind 'g') or 1 + G ('s').

    Returns ``(ω, |H(jω)|, ±1)`` sorted by ω; +1 a local maximum, -1 a local minimum.  Brackets
    of sign changes of d|H|²/dω on the grid whose neighbourhood is flat to 1e-10 relative are
    rounding noise and skipped.
    """
    off = 1.0 if kind == "s" else 0.0

    def deriv(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        g, dg = sys.g_and_dg(x)
        h = g + off
        return np.abs(h), 2.0 * np.real(np.conj(h) * dg)

    mag, der = deriv(w)
    ok = np.isfinite(der) & np.isfinite(mag)
    w, mag, der = w[ok], mag[ok], der[ok]
    pos = der > 0
    neg = der < 0
    is_max = pos[:-1] & ~pos[1:]
    is_min = neg[:-1] & ~neg[1:]
    out: list[tuple[float, float, int]] = []
    m = len(w)
    for i in np.nonzero(is_max | is_min)[0]:
        typ = 1 if is_max[i] else -1
        seg = mag[max(i - 1, 0) : min(i + 3, m)]
        if seg.max() - seg.min() <= _FLAT_RTOL * seg.max():
            continue
        lo, hi = float(w[i]), float(w[i + 1])
        x = hi if der[i + 1] == 0.0 else _root(lambda x: _nan_to_zero(sys.dphi1(x, off)), lo, hi)
        out.append((x, abs(sys.g1(x) + off), typ))
    return out


def _prominent_maxima(
    stat: list[tuple[float, float, int]], left_end: float, right_end: float
) -> list[tuple[float, float]]:
    """Local maxima exceeding both neighbouring minima (or end values) by 1e-9 relative."""
    out = []
    for i, (x, v, typ) in enumerate(stat):
        if typ != 1:
            continue
        left = next((s[1] for s in reversed(stat[:i]) if s[2] == -1), left_end)
        right = next((s[1] for s in stat[i + 1 :] if s[2] == -1), right_end)
        if v > (1.0 + _PROMINENCE_RTOL) * max(left, right):
            out.append((x, v))
    return out


def _largest_local_max(sys: _System) -> tuple[float, float] | None:
    """(ω rad/s, |G|) of the largest local maximum of |G(jω)| over ω > 0, or None."""
    dc = abs(sys.dc)
    hf = abs(sys.d)
    w = sys.grid(np.zeros(0))
    stat = _stationary(sys, w, "g")
    maxima = _prominent_maxima(stat, dc, hf)
    # Verification (BBBS-like): any interval of the superlevel set {|G| > best} found from the
    # exact level crossings contains a higher local maximum (interior interval) or possibly one
    # (interval touching DC / ∞); search those densely and repeat.
    for _ in range(3):
        if not maxima:
            break
        best = max(v for _, v in maxima)
        level = best * (1.0 + 1e-7)
        roots, dirs = _crossings(sys, level)
        if not roots:
            break
        edges = [0.0, *roots, math.inf]
        above = [dc > level] + [d > 0 for d in dirs]
        extra: list[NDArray[np.float64]] = []
        for j, up in enumerate(above):
            if not up:
                continue
            lo, hi = edges[j], edges[j + 1]
            if lo == 0.0:
                lo = hi * 1e-4
            if math.isinf(hi):
                hi = lo * 1e4
            extra.append(np.geomspace(lo, hi, 201))
        if not extra:
            break
        w2 = np.unique(np.concatenate(extra))
        new = _prominent_maxima(_stationary(sys, w2, "g"), dc, hf)
        new = [p for p in new if p[1] > best]
        if not new:
            break
        maxima.extend(new)
    if not maxima:
        return None
    return max(maxima, key=lambda p: p[1])


@_quiet
def resonant_peak(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, *, require_stable: bool = True
) -> Peak:
    """The resonant peak: the largest local maximum of ``|G(jω)|`` over ω > 0.

    Parameters
    ----------
    A, B, C, D : array_like
        The state space (see :func:`dc_gain`).
    require_stable : bool, optional
        If True (default) an unstable system returns ``Peak(nan, nan, False, nan)``.

    Returns
    -------
    Peak
        ``magnitude_db`` relative to ``|G(0)|``, ``frequency_hz`` in Hz, ``exists``, and the
        absolute ``magnitude``.  No local maximum (``|G|`` monotone non-increasing, e.g. a lag
        or a second-order system with ζ ≥ 1/√2): ``exists=False``, ``magnitude_db=0.0``,
        ``frequency_hz=nan`` (the maximum is at DC); if ``|G|`` instead rises monotonically to
        ``|D|`` the supremum is reported at ``frequency_hz=inf``.  The largest local maximum may
        lie below the DC level (negative ``magnitude_db``).  ``G(0)`` zero or infinite: the peak
        is still located (``frequency_hz``, ``magnitude``) but ``magnitude_db`` is nan.

    Raises
    ------
    ValueError
        On invalid A, B, C, D (wrong shapes, complex or non-finite entries).

    Notes
    -----
    Stationary points are the roots of ``d|G|²/dω = 2 Re(conj(G) dG/dω)`` with
    ``dG/dω = -j C (jωI - A)^{-2} B`` (exact); they are bracketed on the adaptive grid and
    refined by ``brentq`` (≈1e-13 relative in ω, far better than a golden-section search on
    ``|G|`` could give).  Maxima whose prominence is below 1e-9 relative (rounding ripple of a
    maximally flat response) are ignored.  The result is then verified with exact level
    crossings at the found peak value: any part of the superlevel set not explained by it is
    searched again, so a narrow peak between grid points is not missed.
    """
    sys = _System(*_check_system(A, B, C, D))
    if require_stable and not sys.stable():
        return _NAN_PEAK
    dc = abs(sys.dc)
    found = _largest_local_max(sys)
    finite_dc = math.isfinite(dc) and dc > 0.0
    if found is None:
        if not finite_dc:
            return Peak(math.nan, math.nan, False, math.nan)
        if abs(sys.d) > dc * (1.0 + _PROMINENCE_RTOL):  # (an all-pass is flat: max at DC)
            return Peak(20.0 * math.log10(abs(sys.d) / dc), math.inf, False, abs(sys.d))
        return Peak(0.0, math.nan, False, dc)
    w, v = found
    db = 20.0 * math.log10(v / dc) if finite_dc else math.nan
    return Peak(db, w / _TWO_PI, True, v)


# --------------------------------------------------------------------------------------------
# phase
# --------------------------------------------------------------------------------------------


def _phase_rad(sys: _System, w_targets: NDArray[np.float64]) -> NDArray[np.float64]:
    """Continuous phase (rad) of G(jω)/sgn at ω ≥ 0, unwrapped from ω → 0+."""
    feat = sys.features()
    pos = w_targets[w_targets > 0]
    ref = np.concatenate([feat, pos])
    org = sys.origin
    k, sgn = org.order, org.sign  # G ≈ K s^k near the origin, sgn = sign(K)
    g_min = float(ref.min()) if ref.size else 1.0
    # Start well below every feature (the residual angle of G/(K s^k) there is then small, so
    # the branch is unambiguous; its value is computed exactly) but far above the rounding-level
    # eigenvalues δ of poles at the origin (a Jordan chain of length 3 gives δ ~ 1e-6‖A‖, and
    # the resolvent next to it is accurate only to ~eps‖A‖³/ω³).
    delta = float(np.max(np.abs(sys.lam[np.abs(sys.lam) <= org.pole_tol]), initial=0.0))
    w0 = 1e-3 * g_min if 1e-3 * g_min > 1e3 * delta else math.sqrt(delta * g_min)
    phi0 = 0.5 * math.pi * k + float(np.angle(sys.g1(w0) / ((1j * w0) ** k * sgn)))
    if pos.size == 0:
        return np.full(w_targets.shape, 0.5 * math.pi * k)
    w = sys.grid(pos)
    w = np.unique(np.concatenate([[w0], w[(w > w0) & (w <= pos.max())], pos]))
    g = sys.g(w)
    # a point exactly on a zero or pole of the imaginary axis has no phase: unwrap around it
    good = np.isfinite(g) & (g != 0)
    bad_targets = w[~good]
    w, g = w[good], g[good]
    if w.size == 0 or w[0] != w0:
        return np.full(w_targets.shape, math.nan)
    # refine where the principal phase increment is large (> 60°)
    for _ in range(40):
        inc = np.angle(g[1:] / g[:-1])
        bad = np.nonzero((np.abs(inc) > math.pi / 3) & (w[1:] > w[:-1] * (1 + 1e-12)))[0]
        if bad.size == 0:
            break
        mid = np.sqrt(w[bad] * w[bad + 1])
        gm = sys.g(mid)
        ok = np.isfinite(gm) & (gm != 0)
        w = np.concatenate([w, mid[ok]])
        order = np.argsort(w, kind="stable")
        w = w[order]
        g = np.concatenate([g, gm[ok]])[order]
    inc = np.angle(g[1:] / g[:-1])
    # what is left are jumps over undamped poles/zeros on the axis: take them as the limit of
    # a damped (left-half-plane) one, -180° over a pole and +180° over a zero
    for i in np.nonzero(np.abs(inc) > math.pi / 3)[0]:
        wm = 0.5 * (w[i] + w[i + 1])
        dp = float(np.min(np.abs(sys.lam - 1j * wm), initial=math.inf))
        dz = float(np.min(np.abs(sys.zeros - 1j * wm), initial=math.inf))
        jump = -math.pi if dp <= dz else math.pi
        inc[i] = jump + float(np.angle(-g[i + 1] / g[i]))  # the jump plus the smooth change
    phase = phi0 + np.concatenate([[0.0], np.cumsum(inc)])
    out = np.interp(w_targets, w, phase)  # targets are grid points: exact lookup
    out[np.isin(w_targets, bad_targets)] = math.nan
    out[w_targets == 0] = 0.5 * math.pi * k
    return out


@_quiet
def phase_deg(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, frequency_hz: ArrayLike = 10.0
) -> float | NDArray[np.float64]:
    """Phase of ``G(j2πf)`` in degrees, relative to the DC sign, unwrapped continuously from DC.

    Convention: the phase of ``G(jω)/sgn(G(0))``, so a pure gain of -1.5 reads 0° and a negative
    DC gain does not add ±180° (the thesis reports the phase lag of an inverted-sign output).
    The phase is continuous in ω starting from DC, so a third-order lag past its corners reads
    e.g. -200° (tending to -270°), never +160°.  With ``k`` poles (zeros) at the origin
    ``G ≈ K s^∓k`` the phase starts at ``∓90°·k`` and ``sgn`` is the sign of ``K``.

    Parameters
    ----------
    A, B, C, D : array_like
        The state space (see :func:`dc_gain`).
    frequency_hz : float or array_like, optional
        Frequency (Hz, ≥ 0, default 10.0).

    Returns
    -------
    float or ndarray
        The phase in degrees (a float for a scalar frequency).  Stability is not required (the
        phase of the analytic ``G(jω)`` is returned).  Past an *undamped* pole or zero on the
        imaginary axis the phase jumps by 180°; it is taken as the limit of a damped one:
        -180° over a pole, +180° over a zero.  Where ``G(jω)`` evaluates to exactly 0 or
        inf (on such a zero or pole), and for ``G ≡ 0``, the phase is nan.

    Raises
    ------
    ValueError
        On invalid A, B, C, D or a negative or non-finite frequency.

    Notes
    -----
    Unwrapped by summing principal phase increments ``∠(G(jω_{i+1})/G(jω_i))`` along the
    adaptive grid, bisected until every increment is below 60°, so no 360° wrap is lost.
    """
    sys = _System(*_check_system(A, B, C, D))
    f = _real_array(frequency_hz, "frequency_hz")
    if np.any(f < 0):
        raise ValueError(f"frequency_hz must be >= 0, got {f.tolist()}")
    out = np.degrees(_phase_rad(sys, _TWO_PI * f.ravel())).reshape(f.shape)
    return float(out) if out.ndim == 0 else out


def phase_lag_deg(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, frequency_hz: ArrayLike = 10.0
) -> float | NDArray[np.float64]:
    """Phase lag in degrees: ``-phase_deg(A, B, C, D, frequency_hz)`` (positive for a lag)."""
    p = phase_deg(A, B, C, D, frequency_hz)
    return -p


# --------------------------------------------------------------------------------------------
# loop margins
# --------------------------------------------------------------------------------------------


@_quiet
def loop_margins(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike) -> LoopMargins:
    """Gain, phase and stability margins of a loop transfer function ``L`` (``u = -y``).

    Parameters
    ----------
    A, B, C, D : array_like
        State space of the OPEN loop ``L(s)``.  It may be unstable or contain integrators.

    Returns
    -------
    LoopMargins
        Gain margin (absolute and dB) at the phase crossover whose margin is closest to 1 in log
        scale, phase margin (deg, ``mod(∠L, 360) - 180``) at the gain crossover with the smallest
        ``|PM|`` — the selection rules of ``control.stability_margins`` —, the stability margin
        ``inf |1 + L|``, and all crossover frequencies in Hz.  ``inf`` margins and nan crossover
        frequencies where there is no crossing.

    Raises
    ------
    ValueError
        On invalid A, B, C, D.

    Notes
    -----
    Phase crossovers are the roots of ``Im L(jω) = 0`` with ``Re L(jω) < 0``; the DC point counts
    when ``L(0)`` is finite and negative (as in python-control: the loop then has positive DC
    feedback).  Candidates: imaginary-axis zeros of ``L(s) - L(-s)``; gain crossovers:
    Hamiltonian crossings of ``|L| = 1``; both merged into the adaptive grid and refined with
    ``brentq``.  Tangential touches (no sign change) are not crossings, nor is a stretch where
    ``|L| = 1`` or ``∠L = -180°`` holds identically to rounding (an all-pass ``|L| ≡ 1``, a
    double integrator's flat -180°): python-control then reports arbitrary points.  Phase
    crossovers are searched up to 1e4× the fastest pole/zero (beyond, ``G(jω)`` is below rounding
    of its partial fractions and python-control's polynomial method reports spurious crossovers
    at ~1e8 rad/s).  A margin's stability meaning requires the usual Nyquist assumptions (e.g. a
    stable or integrating ``L``); the numbers are returned regardless.
    """
    sys = _System(*_check_system(A, B, C, D))

    # gain crossovers |L| = 1
    wgc, _ = _crossings(sys, 1.0)
    pm_all = [float(np.remainder(np.degrees(np.angle(sys.g1(x))), 360.0) - 180.0) for x in wgc]

    # phase crossovers Im L = 0, Re L < 0
    cand = sys.phase_crossing_candidates()
    w = sys.grid(cand)

    def im_l(x: float) -> float:
        return float(sys.g1(x).imag)

    gw = sys.g(w)
    h = gw.imag / np.abs(gw)  # sin of the phase; nan at |L| = 0 or inf
    keep = np.isfinite(h) & (np.abs(h) > _ON_LINE_RTOL)  # a flat phase of exactly -180° (1/s²)
    w, h = w[keep], h[keep]  # or 0° (a pure gain) has no isolated crossing
    wpc: list[float] = []
    dc = sys.dc
    if math.isfinite(dc) and dc < 0.0:
        wpc.append(0.0)
    for i in np.nonzero((h[:-1] > 0) != (h[1:] > 0))[0]:
        x = _root(im_l, float(w[i]), float(w[i + 1]))
        lx = sys.g1(x)
        # a sign change through a pole on the axis (Im L = ±inf) is not a crossing
        if abs(lx.imag) <= 1e-8 * abs(lx) and lx.real < 0.0:
            wpc.append(x)
    wpc = sorted(set(wpc))
    lpc = [abs(dc) if x == 0.0 else abs(sys.g1(x)) for x in wpc]
    gm_all = [1.0 / v if v > 0 else math.inf for v in lpc]

    if gm_all and not all(math.isinf(g) for g in gm_all):
        j = int(np.argmin([abs(math.log(g)) if g > 0 else math.inf for g in gm_all]))
        gm, wgm = gm_all[j], wpc[j]
    else:
        gm, wgm = math.inf, math.nan
    if pm_all:
        j = int(np.argmin(np.abs(pm_all)))
        pm, wpm = pm_all[j], wgc[j]
    else:
        pm, wpm = math.inf, math.nan
    gm_db = 20.0 * math.log10(gm) if gm > 0 else -math.inf

    # stability margin: min |1 + L|
    stat = _stationary(sys, sys.grid(np.asarray(wgc + wpc, dtype=float)), "s")
    cands = [(abs(1.0 + dc), 0.0)] if math.isfinite(dc) else []
    cands.append((abs(1.0 + sys.d), math.inf))
    cands += [(v, x) for x, v, typ in stat if typ == -1]
    sm, wsm = min(cands)
    return LoopMargins(
        gain_margin=gm,
        gain_margin_db=gm_db,
        phase_margin_deg=pm,
        phase_crossover_hz=wgm / _TWO_PI,
        gain_crossover_hz=wpm / _TWO_PI,
        stability_margin=sm,
        stability_margin_hz=wsm / _TWO_PI,
        phase_crossovers_hz=tuple(x / _TWO_PI for x in wpc),
        gain_crossovers_hz=tuple(x / _TWO_PI for x in wgc),
    )


# --------------------------------------------------------------------------------------------
# poles and stability
# --------------------------------------------------------------------------------------------


def poles(A: ArrayLike) -> PoleData:
    """Poles (eigenvalues of ``A``) with natural frequency in Hz and damping ratio.

    Parameters
    ----------
    A : array_like
        Square real matrix (n×n, n ≥ 0).

    Returns
    -------
    PoleData
        ``values`` (rad/s, complex, sorted by natural frequency then imaginary part),
        ``natural_frequency_hz = |λ|/2π`` and ``damping_ratio = -Re λ/|λ|`` (nan for λ = 0).

    Raises
    ------
    ValueError
        If ``A`` is not square or has complex / non-finite entries.
    """
    a = _check_a(A)
    lam = np.linalg.eigvals(a).astype(complex) if a.shape[0] else np.zeros(0, complex)
    wn = np.abs(lam)
    order = np.lexsort((lam.imag, wn))
    lam, wn = lam[order], wn[order]
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(wn > 0, -lam.real / np.where(wn > 0, wn, 1.0), np.nan)
    for arr in (lam, wn, zeta):
        arr.setflags(write=False)
    fn = wn / _TWO_PI
    fn.setflags(write=False)
    return PoleData(values=lam, natural_frequency_hz=fn, damping_ratio=zeta)


def is_stable(A: ArrayLike, rtol: float = STABILITY_RTOL) -> bool:
    """Asymptotic stability: ``max Re λ(A) < -rtol·max|λ(A)|``.

    Parameters
    ----------
    A : array_like
        Square real matrix.
    rtol : float, optional
        Relative tolerance (default :data:`~.stability.STABILITY_RTOL` = 1e-8): poles within
        ``rtol`` times the spectral radius of the imaginary axis count as unstable, so
        integrators (computed as ``±eps``) and undamped modes are *not* stable.  ``A = 0`` and
        any n×n zero are unstable; a 0×0 ``A`` (pure gain) is stable.

    Returns
    -------
    bool
    """
    return stability.is_stable(_check_a(A), rtol)


# --------------------------------------------------------------------------------------------
# step response
# --------------------------------------------------------------------------------------------

_STEP_MAX_POINTS = 200_000
_STEP_MIN_POINTS = 2_000
_STEP_BLOCK = 256


def _sampled_step(
    mm: NDArray[np.float64], row: NDArray[np.float64], z0: NDArray[np.float64], h: float, npts: int
) -> NDArray[np.float64]:
    """``row @ e^{M k h} z0`` for k = 0..npts, exactly (up to rounding), in O(npts·n) flops.

    Powers ``Φ^0..Φ^(B-1)`` of ``Φ = e^{Mh}`` by doubling give the outputs of a block of B samples
    as one product with the block's initial state; the block initial states are propagated by
    ``Φ^B`` (one small matrix-vector product per block).
    """
    m1 = mm.shape[0]
    phi = sla.expm(mm * h)
    pw = np.eye(m1)[None]
    while pw.shape[0] < _STEP_BLOCK:
        pw = np.concatenate([pw, pw @ (pw[-1] @ phi)])
    pw = pw[:_STEP_BLOCK]
    phi_b = pw[-1] @ phi
    nb = npts // _STEP_BLOCK + 1
    zs = np.empty((nb, m1))
    z = z0.copy()
    for j in range(nb):
        zs[j] = z
        z = phi_b @ z
    rows = row @ pw  # (B, m1)
    return (zs @ rows.T).ravel()[: npts + 1]


def _nan_step(final: float) -> StepMetrics:
    nan = math.nan
    return StepMetrics(nan, nan, nan, nan, nan, nan, final)


@_quiet
def step_metrics(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    *,
    settling_band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepMetrics:
    """Rise time, settling time, overshoot and undershoot of the unit-step response.

    Parameters
    ----------
    A, B, C, D : array_like
        The state space (see :func:`dc_gain`), zero initial state, unit step at t = 0 (so
        ``y(0) = D``).
    settling_band : float, optional
        Relative settling band (default 0.02 for 2 %), in (0, 1).
    rise_limits : tuple of float, optional
        Rise-time limits as fractions of the final value (default 10 %–90 %).

    Returns
    -------
    StepMetrics
        Times in s, overshoot/undershoot in %, all relative to ``y_f = G(0)`` and sign-aware
        (the response is multiplied by ``sgn(y_f)``, as ``control.step_info`` does).  For an
        unstable system (no final value) every metric and ``final_value`` are nan; for
        ``G(0) = 0`` the metrics are nan and ``final_value`` is 0.0.

    Raises
    ------
    ValueError
        On invalid A, B, C, D or limits.

    Notes
    -----
    The response is exact: with ``M = [[A, B], [0, 0]]`` and ``z = [x; 1]``, ``z(t+h) = e^{Mh}
    z(t)`` is evaluated on a uniform grid (by blocks of matrix powers, one matrix product for all
    samples; the first four steps again 32× finer), then every crossing (10 %, 90 %, the last
    exit from the band, the extremes) is refined with ``brentq`` on the exact
    ``y(t) = [C, D] e^{Mt} z(0)`` (on ``y'`` for the extremes).
    The horizon makes ``Σ|ρ_i| e^{Re λ_i T} ≤ band·|y_f|/10`` for the modal amplitudes ``ρ_i``
    of ``y - y_f`` (rigorous for a diagonalisable A; defective A: doubled until the end of the
    record is settled); an overshoot peak later than that is below ``band/10`` and, like any
    extreme after the horizon, not reported.  The step is ``1/(10 ω_max)`` (ω_max the fastest
    mode present in the response), the number of samples clipped to [2e3, 2e5]; a feature
    shorter than the step (possible only when clipped) could be missed.
    """
    band = float(settling_band)
    lo_lim, hi_lim = (float(v) for v in rise_limits)
    if not 0.0 < band < 1.0:
        raise ValueError(f"settling_band must be in (0, 1), got {settling_band!r}")
    if not 0.0 <= lo_lim < hi_lim <= 1.0:
        raise ValueError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits!r}")
    sys = _System(*_check_system(A, B, C, D))
    n, a, b, c, d = sys.n, sys.a, sys.b, sys.c, sys.d
    if not sys.stable():
        return _nan_step(math.nan)
    yf = sys.dc
    if yf == 0.0:
        return _nan_step(0.0)
    sgn = math.copysign(1.0, yf)
    ayf = abs(yf)
    if n == 0:  # pure gain: y ≡ D = y_f from t = 0
        return StepMetrics(0.0, 0.0, 0.0, 0.0, math.inf, yf, yf)

    # horizon and step
    lam_v, v = sys.lam, sys.v
    sigma = float(np.max(lam_v.real))
    tol_e = 0.1 * band * ayf
    rho: NDArray[np.float64] | None = None
    if sys.cond_v < stability.ENVELOPE_KAPPA_MAX:
        xt = np.linalg.solve(a, b)
        rho = np.abs((c @ v) * np.linalg.solve(v, xt.astype(complex)))
    if rho is not None and np.all(np.isfinite(rho)):
        decay = lam_v.real

        def env(t: float) -> float:
            return float(np.sum(rho * np.exp(decay * t))) - tol_e

        t_end = 1.0 / -sigma
        while env(t_end) > 0.0:
            t_end *= 2.0
        t_end = _root(env, 0.0, t_end) if env(0.0) > 0.0 else 1.0 / -sigma
        relevant = rho > 1e-9 * max(float(rho.sum()), 1e-300)
        w_fast = float(np.max(np.abs(lam_v[relevant]), initial=0.0)) or sys.rho
        rigorous = True
    else:
        t_end = 20.0 / -sigma
        w_fast = sys.rho
        rigorous = False
    t_end = max(t_end, 1e-300)

    mm = np.zeros((n + 1, n + 1))
    mm[:n, :n] = a
    mm[:n, n] = b
    z0 = np.zeros(n + 1)
    z0[n] = 1.0
    ct = np.concatenate([c, [d]])
    cd = np.concatenate([c @ a, [c @ b]])  # y' = C (A x + B)

    for _ in range(5):
        h = 1.0 / (10.0 * w_fast) if w_fast > 0 else t_end / _STEP_MIN_POINTS
        npts = int(min(max(math.ceil(t_end / h), _STEP_MIN_POINTS), _STEP_MAX_POINTS))
        h = t_end / npts
        y = _sampled_step(mm, ct, z0, h, npts)
        u = sgn * y / ayf  # normalised: final value 1
        if rigorous or np.all(np.abs(u[int(0.8 * npts) :] - 1.0) <= band):
            break
        t_end *= 2.0
    t = h * np.arange(npts + 1)
    # a 32× finer record of the first 4 steps: wrong-way starts of non-minimum-phase systems
    # can be shorter than the step
    nf = 4 * 32
    yf_ = _sampled_step(mm, ct, z0, h / 32.0, nf)
    t = np.concatenate([h / 32.0 * np.arange(nf), t[4:]])
    y = np.concatenate([yf_[:nf], y[4:]])
    u = sgn * y / ayf
    npts = len(t) - 1

    def y_at(tt: float, row: NDArray[np.float64] = ct) -> float:
        return float(row @ (sla.expm(mm * tt) @ z0))

    def first_reach(level: float) -> float:
        idx = np.nonzero(u >= level)[0]
        if idx.size == 0:
            return math.nan
        k = int(idx[0])
        if k == 0:
            return 0.0
        return _root(lambda s: sgn * y_at(s) / ayf - level, float(t[k - 1]), float(t[k]))

    t_lo, t_hi = first_reach(lo_lim), first_reach(hi_lim)
    rise = t_hi - t_lo

    out = np.nonzero(np.abs(u - 1.0) > band)[0]
    if out.size == 0:
        settle = 0.0
    elif out[-1] >= npts:
        settle = math.nan
    else:
        k = int(out[-1])
        settle = _root(
            lambda s: (sgn * y_at(s) / ayf - 1.0) ** 2 - band**2, float(t[k]), float(t[k + 1])
        )

    def extreme(k: int, direction: float) -> tuple[float, float]:
        """Refine the extreme of direction·u at sample k via the root of y'."""
        if k == 0 or k >= npts:
            return float(t[k]), float(y[k])

        def dy(s: float) -> float:
            return direction * sgn * y_at(s, cd)

        t0, t1, t2 = float(t[k - 1]), float(t[k]), float(t[k + 1])
        d0, d1, d2 = dy(t0), dy(t1), dy(t2)
        if d0 > 0 >= d1:
            tp = _root(dy, t0, t1)
        elif d1 > 0 >= d2:
            tp = _root(dy, t1, t2)
        else:
            tp = t1
        return tp, y_at(tp)

    kmax = int(np.argmax(u))
    if u[kmax] > 1.0:
        tp, yp = extreme(kmax, 1.0)
        overshoot = 100.0 * (sgn * yp / ayf - 1.0)
    else:
        tp, yp, overshoot = math.inf, yf, 0.0
    kmin = int(np.argmin(u))
    if u[kmin] < 0.0:
        _, ymin = extreme(kmin, -1.0)
        undershoot = -100.0 * sgn * ymin / ayf
    else:
        undershoot = 0.0
    return StepMetrics(
        rise_time_s=rise,
        settling_time_s=settle,
        overshoot_pct=overshoot,
        undershoot_pct=undershoot,
        peak_time_s=tp,
        peak_value=yp,
        final_value=yf,
    )
