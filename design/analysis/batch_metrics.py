"""Batched −3 dB bandwidth and resonant peak of many SISO continuous-time state-space systems.

:func:`batch_frequency_metrics` takes stacks ``A (N, n, n)``, ``B``, ``C``, ``D`` and returns,
for every sample, the DC gain, the (first and upper) −3 dB bandwidth and the resonant peak,
certified against the modal model (no crossing or peak can be missed) without a dense grid.
Definitions, algorithm and the proof: ``docs/batch-metrics.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from swashlab.design.analysis import kernels
from swashlab.design.analysis.arrays import BoolArray as _B
from swashlab.design.analysis.arrays import ComplexArray as _C
from swashlab.design.analysis.arrays import FloatArray as _F
from swashlab.design.analysis.arrays import IndexArray as _I
from swashlab.design.analysis.modal import (
    ModalStack,
    dc_gain,
    interval_sums,
    pair_terms,
)
from swashlab.design.analysis.threads import one_blas_thread

__all__ = [
    "LEVEL_SQ_3DB",
    "FrequencyMetrics",
    "SystemFrequencyMetrics",
    "batch_frequency_metrics",
    "certified_fast_path",
    "channel_metrics",
    "empty_channel_metrics",
    "frequency_metrics",
    "robust_sample",
]

_TWO_PI = 2.0 * np.pi
_EPS = np.finfo(float).eps
_SLACK = 64.0 * _EPS
LEVEL_SQ_3DB = 10.0 ** (-3.0 / 10.0)
"""``(|G|/|G(0)|)²`` on the −3 dB bandwidth line."""
_TINY_REL = 1e-10  # variation bound below which an interval cannot hide a peak that matters
_PEAK_RANGE = 3.0  # peaks are searched for over 0 < ω <= _PEAK_RANGE * max|λ_k|
_MAX_ROUNDS = 60  # bisection rounds before a sample goes to the robust path
_NEWTON_ITERS = 100
_NEWTON_RTOL = 1e-13  # relative step in x = ω² at which Newton stops
_EVAL_BLOCK = 1024  # samples per block when sampling the grid (keeps temporaries in cache)
# grid offsets, in half-widths Im(μ_k), around each mode's peak Re(μ_k) in x = ω²
_LOCAL_T = np.array([-6.0, -3.5, -2.0, -1.25, -0.7, -0.35, 0.0, 0.35, 0.7, 1.25, 2.0, 3.5, 6.0])
_COARSE_POINTS = 16  # log-spaced points over [0.1·min|λ|, 3·max|λ|]
_FAR_LOW = np.array([1e-4, 1e-2, 0.3])  # × 0.1·min|λ|
_FAR_HIGH = np.array([3.0, 30.0, 1e3])  # × 3·max|λ|


@dataclass(frozen=True)
class FrequencyMetrics:
    """Frequency-domain metrics of N SISO systems, one array entry per sample.

    Attributes
    ----------
    dc_gain : ndarray of float, shape (N,)
        Signed DC gain ``D − C A⁻¹ B``, in output units per input unit.
    bandwidth_hz : ndarray of float, shape (N,)
        First frequency where ``|G|`` falls to ``|G(0)|·10^(drop_db/20)``, in Hz (``inf`` if
        never, ``nan`` if unstable or ``G(0) = 0``).
    upper_bandwidth_hz : ndarray of float, shape (N,)
        Highest frequency above which ``|G|`` stays below that line, in Hz (``inf`` if it never
        does, ``nan`` if unstable or ``G(0) = 0``).
    peak_db : ndarray of float, shape (N,)
        Largest local maximum of ``|G|`` relative to ``|G(0)|``, in dB (0 without a peak,
        ``nan`` if unstable or ``G(0) = 0``).
    peak_hz : ndarray of float, shape (N,)
        Frequency of that maximum, in Hz (``nan`` without a peak or if unstable).
    has_peak : ndarray of bool, shape (N,)
        Whether ``|G|`` has a local maximum at 0 < ω ≤ 3·max|λ_k|.
    stable : ndarray of bool, shape (N,)
        Whether every eigenvalue of A has a real part below ``−1e-8·max|λ|``.
    max_real_pole : ndarray of float, shape (N,)
        Largest real part of the eigenvalues of A, in rad/s.
    fallback : ndarray of bool, shape (N,)
        Whether the sample was evaluated by the robust dense-grid path (ill-conditioned
        eigenvectors or an interval that could not be certified) instead of the certified
        modal path.
    """

    dc_gain: NDArray[np.float64]
    bandwidth_hz: NDArray[np.float64]
    upper_bandwidth_hz: NDArray[np.float64]
    peak_db: NDArray[np.float64]
    peak_hz: NDArray[np.float64]
    has_peak: NDArray[np.bool_]
    stable: NDArray[np.bool_]
    max_real_pole: NDArray[np.float64]
    fallback: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.dc_gain.shape[0])

    def sample(self, i: int) -> SystemFrequencyMetrics:
        """Metrics of sample ``i`` as plain Python scalars."""
        return SystemFrequencyMetrics(
            dc_gain=float(self.dc_gain[i]),
            bandwidth_hz=float(self.bandwidth_hz[i]),
            upper_bandwidth_hz=float(self.upper_bandwidth_hz[i]),
            peak_db=float(self.peak_db[i]),
            peak_hz=float(self.peak_hz[i]),
            has_peak=bool(self.has_peak[i]),
            stable=bool(self.stable[i]),
            max_real_pole=float(self.max_real_pole[i]),
            fallback=bool(self.fallback[i]),
        )


@dataclass(frozen=True)
class SystemFrequencyMetrics:
    """Frequency-domain metrics of one SISO system (one sample of :class:`FrequencyMetrics`)."""

    dc_gain: float
    """Signed ``D − C A⁻¹ B``."""
    bandwidth_hz: float
    """First −3 dB frequency [Hz]."""
    upper_bandwidth_hz: float
    """Highest −3 dB crossing [Hz]."""
    has_peak: bool
    peak_db: float
    """Largest local maximum re ``|G(0)|`` [dB] (0 without a peak)."""
    peak_hz: float
    """Its frequency [Hz]."""
    stable: bool
    max_real_pole: float
    """[rad/s]"""
    fallback: bool
    """Evaluated by the robust dense-grid path."""


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def empty_channel_metrics(n: int) -> dict[str, np.ndarray]:
    """The channel metrics of ``n`` samples before any is computed: nan, and no peak."""
    out = {
        k: np.full(n, np.nan)
        for k in ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz")
    }
    out["has_peak"] = np.zeros(n, dtype=bool)
    return out


def _empty_metrics(n: int) -> dict[str, np.ndarray]:
    """Every field of :class:`FrequencyMetrics` for ``n`` samples before any is computed."""
    return {
        **empty_channel_metrics(n),
        "stable": np.zeros(n, dtype=bool),
        "max_real_pole": np.full(n, np.nan),
        "fallback": np.zeros(n, dtype=bool),
    }


@one_blas_thread
def batch_frequency_metrics(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    *,
    drop_db: float = -3.0,
    chunk: int = 20000,
) -> FrequencyMetrics:
    """Bandwidth, upper bandwidth and resonant peak of N SISO state-space systems at once.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices, in 1/s.
    B : array_like, shape (N, n) or (N, n, 1)
        Input vectors.
    C : array_like, shape (N, n) or (N, 1, n)
        Output vectors.
    D : array_like, shape (N,) (also accepted: (N, 1), (N, 1, 1))
        Feedthrough, in output units per input unit.
    drop_db : float, optional
        Level of the bandwidth line relative to ``|G(0)|``, in dB; negative. Default −3 dB.
    chunk : int, optional
        Samples processed at a time; bounds memory (≈ 10 kB per sample for n = 7).

    Returns
    -------
    FrequencyMetrics
        One entry per sample; definitions in docs/batch-metrics.md.

    Raises
    ------
    ValueError
        If an argument has the wrong shape, is not real, or holds non-finite values (the
        message names it), or if ``drop_db`` is not negative or ``chunk`` not positive.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[[-1.0]]]); B = np.ones((1, 1)); C = np.ones((1, 1)); D = np.zeros(1)
    >>> m = batch_frequency_metrics(A, B, C, D)
    >>> round(float(m.bandwidth_hz[0]) * 2 * np.pi, 6)  # first-order lag: 1/τ rad/s
    0.997628
    """
    A_, B_, C_, D_ = _validate(A, B, C, D)
    drop = float(drop_db)
    if not np.isfinite(drop) or drop >= 0.0:
        raise ValueError(f"drop_db must be a finite negative number of dB, got {drop_db!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    level_sq = 10.0 ** (drop / 10.0)  # (|G|/|G(0)|)² on the bandwidth line

    N = A_.shape[0]
    out = _empty_metrics(N)
    for start in range(0, N, int(chunk)):
        sl = slice(start, min(N, start + int(chunk)))
        res = _chunk_metrics(A_[sl], B_[sl], C_[sl], D_[sl], level_sq)
        for key, val in res.items():
            out[key][sl] = val
    return FrequencyMetrics(**out)


def frequency_metrics(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike | float = 0.0, *, drop_db: float = -3.0
) -> SystemFrequencyMetrics:
    """Bandwidth, upper bandwidth and resonant peak of one SISO state-space system.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix, in 1/s.
    B : array_like, shape (n,) or (n, 1)
        Input vector.
    C : array_like, shape (n,) or (1, n)
        Output vector.
    D : float or array_like of size 1, optional
        Feedthrough. Default 0.
    drop_db : float, optional
        Level of the bandwidth line relative to ``|G(0)|``, in dB. Default −3 dB.

    Returns
    -------
    SystemFrequencyMetrics
        The metrics as Python scalars (see :class:`FrequencyMetrics`).
    """
    A_ = np.asarray(A)
    if A_.ndim != 2:
        raise ValueError(f"A must be a square 2-D array, got shape {A_.shape}")
    D_ = np.asarray(D)
    if D_.size != 1:
        raise ValueError(f"D must be a scalar for a SISO system, got shape {D_.shape}")
    B_ = np.asarray(B)
    C_ = np.asarray(C)
    return batch_frequency_metrics(
        A_[None], B_[None], C_[None], D_.reshape(1), drop_db=drop_db
    ).sample(0)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def _as_real(name: str, value: ArrayLike) -> _F:
    arr = np.asarray(value)
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.floating)
        or np.issubdtype(arr.dtype, np.integer)
        or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} holds non-finite values (nan or inf)")
    return arr


def _validate(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike) -> tuple[_F, ...]:
    A_ = _as_real("A", A)
    if A_.ndim != 3 or A_.shape[1] != A_.shape[2] or A_.shape[1] < 1:
        raise ValueError(f"A must have shape (N, n, n) with n >= 1, got {A_.shape}")
    N, n = A_.shape[0], A_.shape[1]
    B_ = _as_real("B", B)
    if B_.shape == (N, n, 1):
        B_ = B_[:, :, 0]
    if B_.shape != (N, n):
        raise ValueError(f"B must have shape ({N}, {n}) or ({N}, {n}, 1), got {B_.shape}")
    C_ = _as_real("C", C)
    if C_.shape == (N, 1, n):
        C_ = C_[:, 0, :]
    if C_.shape != (N, n):
        raise ValueError(f"C must have shape ({N}, {n}) or ({N}, 1, {n}), got {C_.shape}")
    D_ = _as_real("D", D)
    if D_.shape in ((N, 1), (N, 1, 1)):
        D_ = D_.reshape(N)
    if D_.shape != (N,):
        raise ValueError(f"D must have shape ({N},), got {D_.shape}")
    return A_, B_, C_, D_


# --------------------------------------------------------------------------------------------
# one chunk
# --------------------------------------------------------------------------------------------


def _chunk_metrics(A: _F, B: _F, C: _F, D: _F, level_sq: float) -> dict[str, NDArray]:
    """Metrics of one chunk: modal decomposition, certified fast path, robust path."""
    res = _empty_metrics(B.shape[0])
    if B.shape[0] == 0:
        return res
    modal = ModalStack(A)
    res["max_real_pole"] = modal.max_real_pole
    res["stable"] = modal.stable
    channel, robust = channel_metrics(modal, B, C, D, level_sq)
    res.update(channel)
    res["fallback"][robust] = True
    return res


def channel_metrics(
    modal: ModalStack, b: _F, c: _F, d: _F, level_sq: float = LEVEL_SQ_3DB, r: _C | None = None
) -> tuple[dict[str, NDArray], _I]:
    """The channel metrics of one output of the decomposed stack ``modal`` and the robust rows.

    ``b``, ``c`` (N, n) and ``d`` (N,) are the channel's input, output and feedthrough; ``r``
    its residues (N, n) when the caller already has them. Stable, well-conditioned samples take
    :func:`certified_fast_path`; the others and those it cannot certify, :func:`robust_sample`
    (their indices are returned); unstable samples keep only the algebraic DC gain.
    """
    N = b.shape[0]
    res = empty_channel_metrics(N)
    stable = modal.stable
    unstable = np.flatnonzero(~stable)
    if unstable.size:
        res["dc_gain"][unstable] = dc_gain(modal.a[unstable], b[unstable], c[unstable], d[unstable])
    fast = np.flatnonzero(stable & modal.modal_ok)
    robust = list(np.flatnonzero(stable & ~modal.modal_ok))
    if fast.size:
        sel = slice(None) if fast.size == N else fast
        r_fast = modal.residues(b, c, fast) if r is None else r[sel]
        fres, failed = certified_fast_path(modal.lam[sel], r_fast, d[sel], level_sq)
        for key, val in fres.items():
            res[key][fast] = val
        robust.extend(fast[failed].tolist())
    for i in robust:
        for key, val in robust_sample(modal.a[i], b[i], c[i], float(d[i]), level_sq).items():
            res[key][i] = val
    return res, np.array(robust, dtype=np.intp)


# --------------------------------------------------------------------------------------------
# certified modal fast path
# --------------------------------------------------------------------------------------------


@dataclass
class _Model:
    """``F(x) = |G(j√x)|² = d2 + Re Σ c_k/(x − μ_k)`` for K samples (padded terms: c = 0)."""

    mu: _C  # (K, m)
    c: _C  # (K, m)
    absc: _F  # (K, m)
    d2: _F  # (K,)

    def take(self, idx: _I) -> _Model:
        return _Model(self.mu[idx], self.c[idx], self.absc[idx], self.d2[idx])


def certified_fast_path(lam: _C, r: _C, D: _F, level_sq: float) -> tuple[dict[str, NDArray], _B]:
    """Certified metrics from poles ``lam (K, n)`` and residues ``r (K, n)``.

    The modal fast path of :func:`batch_frequency_metrics` for stable samples whose
    eigenvectors are well conditioned; ``failed`` marks samples it could not certify, which
    belong to :func:`robust_sample`. Public so that callers sharing one eigen-decomposition
    (the sweep engine) get identical numbers.
    """
    K = lam.shape[0]
    dc = D - np.sum(r / lam, axis=1).real
    dc_scale = np.abs(D) + np.sum(np.abs(r / lam), axis=1)
    zero_dc = np.abs(dc) <= 1e-12 * dc_scale
    F0 = dc * dc
    L2 = np.where(zero_dc, 0.0, F0 * level_sq)

    # F(x) = D² + Σ c_k/(x − μ_k),  c_k = −2 λ_k r_k G(−λ_k),  μ_k = −λ_k². Keep one member of
    # each conjugate pair (weight 2), ordered so that modes with a magnitude peak (Re μ > 0,
    # i.e. ζ < 1/√2) come first, then the other kept ones, then padding (c = 0)
    terms = kernels.pair_terms(lam, lam, r)  # the indices and both gathers in one pass
    if terms is None:
        sel, valid, local_ok = pair_terms(lam)
        lam_k = np.take_along_axis(lam, sel, axis=1)
        r_k = np.take_along_axis(r, sel, axis=1)
    else:
        _, valid, local_ok, (lam_k, r_k) = terms
    m_loc = local_ok.shape[1]
    if kernels.available() and lam.shape[1] <= kernels.MAX_TERMS:  # bit-identical
        g_neg = kernels.g_neg(lam_k, lam, r, D)
    else:
        g_neg = D[:, None] + np.sum(r[:, None, :] / (-lam_k[:, :, None] - lam[:, None, :]), axis=2)
    weight = np.where(lam_k.imag > 0.0, -4.0, -2.0)
    c = np.where(valid, weight * lam_k * r_k * g_neg, 0.0)
    mu = np.where(valid, -(lam_k * lam_k), -1.0 + 0.0j)
    model = _Model(mu=mu, c=c, absc=np.abs(c), d2=D * D)

    # grid in x = ω² ------------------------------------------------------------------------
    wn = np.where(valid, np.sqrt(np.abs(mu)), np.nan)  # |λ_k|
    w_lo = 0.1 * np.nanmin(wn, axis=1)
    w_hi = _PEAK_RANGE * np.nanmax(wn, axis=1)
    x_peak_max = w_hi * w_hi
    u = np.linspace(0.0, 1.0, _COARSE_POINTS)
    coarse = w_lo[:, None] * (w_hi / w_lo)[:, None] ** u[None, :]
    fused = kernels.fm_grid(
        (model.mu, model.c, model.absc, model.d2, L2, zero_dc, x_peak_max, F0),
        (local_ok, w_lo, w_hi, coarse, np.concatenate([_FAR_LOW, _FAR_HIGH]), _LOCAL_T),
        _SLACK,
        _TINY_REL,
    )
    if fused is None:
        far = np.concatenate(
            [w_lo[:, None] * _FAR_LOW[None, :], w_hi[:, None] * _FAR_HIGH[None, :]], axis=1
        )
        mur, mui = mu.real[:, :m_loc], mu.imag[:, :m_loc]
        xloc = mur[:, :, None] + _LOCAL_T[None, None, :] * mui[:, :, None]
        xloc = np.where(local_ok[:, :, None] & (xloc > 0.0), xloc, 0.0).reshape(K, -1)
        x = np.concatenate([np.zeros((K, 1)), far**2, coarse**2, xloc], axis=1)
        x.sort(axis=1)

        Fg, F1g, F2g = _blocked(_eval_points, x, model.mu, model.c, model.d2)
        Fg[:, 0] = F0  # F(0) from the modal DC gain (equal to rounding)

        # intervals [x_i, x_(i+1)], and the tail [x_last, ∞) where F = D², F' = F'' = 0
        zcol = np.zeros((K, 1))
        grid = (
            x,
            np.concatenate([x[:, 1:], np.full((K, 1), np.inf)], axis=1),
            Fg,
            F1g,
            F2g,
            np.concatenate([Fg[:, 1:], model.d2[:, None]], axis=1),
            np.concatenate([F1g[:, 1:], zcol], axis=1),
            np.concatenate([F2g[:, 1:], zcol], axis=1),
        )
        certified = _certify_grid(grid, model, L2, zero_dc, x_peak_max)
    else:
        p_lo, grid_cross, grid_peaks, grid_upper, undecided = fused
        certified = (
            p_lo,
            _Intervals(*grid_cross),
            _Intervals(*grid_peaks),
            grid_upper,
            _Intervals(*undecided),
        )
    cross, peaks, failed = _certify_all(*certified, model, L2, zero_dc, x_peak_max)

    # refinement -------------------------------------------------------------------------
    bw = np.full(K, np.inf)
    ubw = np.full(K, np.inf)
    if cross.s.size and fused is not None:  # the same brackets, Newton's glue in C
        first, last, idx = kernels.fm_first_last(cross.s, cross.a, cross.b, K)
        xr = _refine_crossings_compiled(cross.select(idx), model, L2)
    elif cross.s.size:
        first, last = _first_last(cross)
        idx = np.unique(np.concatenate([first, last]))
        sub = cross.select(idx)
        xr = _refine_crossings(sub, model.take(sub.s), L2[sub.s])
    if cross.s.size:
        root = np.empty(cross.s.size)
        root[idx] = xr
        bw[cross.s[first]] = np.sqrt(root[first]) / _TWO_PI
        ubw[cross.s[last]] = np.sqrt(root[last]) / _TWO_PI
    ubw = np.where(model.d2 < L2, ubw, np.inf)
    bw = np.where(zero_dc, np.nan, bw)
    ubw = np.where(zero_dc, np.nan, ubw)

    peak_x = np.full(K, np.nan)
    peak_F = np.full(K, -np.inf)
    if peaks.s.size and fused is not None:  # Newton and the largest peak per row in C
        br = (peaks.s, peaks.a, peaks.b, peaks.F1a, peaks.F1b)
        _, _, peak_x, peak_F = kernels.fm_peaks(
            br, model.mu, model.c, model.d2, _NEWTON_ITERS, _NEWTON_RTOL
        )
    elif peaks.s.size:
        xp, Fp = _refine_peaks(peaks, model.take(peaks.s))
        order_p = np.lexsort((-Fp, peaks.s))
        s_sorted = peaks.s[order_p]
        firsts = np.flatnonzero(np.r_[True, s_sorted[1:] != s_sorted[:-1]])
        best = order_p[firsts]
        peak_x[peaks.s[best]] = xp[best]
        peak_F[peaks.s[best]] = Fp[best]
    has_peak = np.isfinite(peak_x)
    with np.errstate(divide="ignore", invalid="ignore"):
        pdb = np.where(has_peak, 10.0 * np.log10(peak_F / F0), 0.0)
    pdb = np.where(zero_dc & has_peak, np.nan, pdb)
    res = {
        "dc_gain": dc,
        "bandwidth_hz": bw,
        "upper_bandwidth_hz": ubw,
        "peak_db": pdb,
        "peak_hz": np.where(has_peak, np.sqrt(peak_x) / _TWO_PI, np.nan),
        "has_peak": has_peak,
    }
    return res, failed


def _blocked(
    func: Callable[..., tuple[NDArray, ...]], x: _F, mu: _C, c: _C, d2: _F
) -> tuple[NDArray, ...]:
    """Apply ``func(x, mu, c, d2)`` to blocks of samples (keeps temporaries in cache)."""
    K = x.shape[0]
    if kernels.available():  # compiled: no temporaries to keep in cache, one call
        return func(x, mu, c, d2)
    outs: tuple[NDArray, ...] | None = None
    for i0 in range(0, K, _EVAL_BLOCK):
        sl = slice(i0, min(K, i0 + _EVAL_BLOCK))
        res = func(x[sl], mu[sl], c[sl], d2[sl])
        if outs is None:
            outs = tuple(np.empty((K, *r.shape[1:]), dtype=r.dtype) for r in res)
        for o, r in zip(outs, res, strict=True):
            o[sl] = r
    assert outs is not None
    return outs


def _eval_rows(x: _F, model: _Model, rows: _I) -> tuple[_F, _F, _F]:
    """:func:`_eval_points` at ``x`` (K, M), row i on the model of sample ``rows[i]``."""
    if kernels.available():  # indexes the models in place instead of gathering them
        return kernels.eval_points(x, model.mu, model.c, model.d2, rows=rows)
    return _eval_points(x, model.mu[rows], model.c[rows], model.d2[rows])


def _eval_points(x: _F, mu: _C, c: _C, d2: _F) -> tuple[_F, _F, _F]:
    """``F``, ``dF/dx`` and ``d²F/dx²`` at ``x (K, M)`` for models ``mu, c (K, m)``.

    With ``x − μ_k = u − jq`` and ``c_k = α + jβ``: ``1/(x − μ_k) = (u + jq)/(u² + q²)``, and
    the real parts of ``c_k w``, ``c_k w²``, ``c_k w³`` are written out in real arithmetic.
    Compiled (bit-identical) by :func:`.kernels.eval_points` when a C compiler is available.
    """
    if kernels.available():
        return kernels.eval_points(x, mu, c, d2)
    F = np.empty_like(x)
    F[...] = d2[:, None]
    F1 = np.zeros_like(x)
    F2 = np.zeros_like(x)
    mur, mui, cr, ci = mu.real, mu.imag, c.real, c.imag
    for k in range(mu.shape[1]):
        sl = slice(k, k + 1)
        q2 = mui[:, sl] ** 2
        al = cr[:, sl]
        bq = ci[:, sl] * mui[:, sl]  # β q
        alq2 = al * q2
        u = x - mur[:, sl]
        u2 = u * u
        inv = 1.0 / (u2 + q2)
        au = al * u
        F += (au - bq) * inv  # Re(c w) = (α u − β q)/(u² + q²)
        inv2 = inv * inv
        F1 -= (u * (au - 2.0 * bq) - alq2) * inv2  # Re(c w²) = (α(u² − q²) − 2βuq)/(u² + q²)²
        # Re(c w³) = (α u (u² − 3q²) − β q (3u² − q²))/(u² + q²)³
        F2 += (2.0 * inv2 * inv) * (u2 * (au - 3.0 * bq) - q2 * (3.0 * au - bq))
    return F, F1, F2


@dataclass
class _Intervals:
    """A flat list of intervals ``[a, b]`` of sample ``s`` with F, F', F'' at both ends."""

    s: _I
    a: _F
    b: _F
    Fa: _F
    F1a: _F
    F2a: _F
    Fb: _F
    F1b: _F
    F2b: _F

    def select(self, idx: NDArray) -> _Intervals:
        return _Intervals(
            self.s[idx],
            self.a[idx],
            self.b[idx],
            self.Fa[idx],
            self.F1a[idx],
            self.F2a[idx],
            self.Fb[idx],
            self.F1b[idx],
            self.F2b[idx],
        )

    @staticmethod
    def concat(parts: list[_Intervals]) -> _Intervals:
        if not parts:
            e = np.empty(0)
            return _Intervals(np.empty(0, dtype=np.intp), e, e, e, e, e, e, e, e)
        return _Intervals(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in ("s", "a", "b", "Fa", "F1a", "F2a", "Fb", "F1b", "F2b")
            )
        )


def _certify_grid(
    grid: tuple[_F, ...], model: _Model, L2: _F, zero_dc: _B, x_peak_max: _F
) -> tuple[_F, _Intervals, _Intervals, _F, _Intervals]:
    """Certify every interval of the grid: ``p_lo`` and the crossing, peak (with their upper
    bounds) and undecided intervals, for :func:`_certify_all`.

    ``grid`` holds ``(a, b, F_a, F'_a, F''_a, F_b, F'_b, F''_b)``, each of shape (K, M).
    """
    K, M = grid[0].shape
    # p_lo: the largest end value of an interval known to hold a (reportable) maximum, a lower
    # bound of the largest maximum; intervals whose upper bound is below it cannot hold it
    p_lo = np.full(K, -np.inf)
    ok = np.empty((K, M), dtype=bool)
    is_cross = np.empty((K, M), dtype=bool)
    is_peak = np.empty((K, M), dtype=bool)
    upper = np.empty((K, M))
    block = K if kernels.available() else _EVAL_BLOCK  # the compiled certificates: one call
    for i0 in range(0, K, max(block, 1)):
        sl = slice(i0, min(K, i0 + block))
        cross_ok, peak_ok, is_cross[sl], has_max, upper[sl], fmax = _certify(
            tuple(g[sl] for g in grid), model, sl, L2, zero_dc, x_peak_max
        )
        p_lo[sl] = np.max(np.where(has_max, fmax, -np.inf), axis=1)
        low = upper[sl] <= p_lo[sl, None]
        ok[sl] = cross_ok & (peak_ok | low)
        is_peak[sl] = has_max & ~low

    def flat(mask: _B) -> tuple[_Intervals, _F]:
        idx = np.flatnonzero(mask)
        return _Intervals(idx // M, *(g.ravel()[idx] for g in grid)), upper.ravel()[idx]

    pk, pk_upper = flat(ok & is_peak)
    return p_lo, flat(ok & is_cross)[0], pk, pk_upper, flat(~ok)[0]


def _certify_all(
    p_lo: _F,
    grid_cross: _Intervals,
    grid_peaks: _Intervals,
    grid_upper: _F,
    iv: _Intervals,
    model: _Model,
    L2: _F,
    zero_dc: _B,
    x_peak_max: _F,
) -> tuple[_Intervals, _Intervals, _B]:
    """Bisect the undecided intervals ``iv``; return the crossing and peak brackets.

    Returns the certified crossing brackets (end values on both sides of ``L2``, ``F`` strictly
    monotone), the peak brackets (``F'`` from + to −, at most one maximum inside, possibly
    the largest) and a per-sample flag of samples given up on.
    """
    cross_parts, peak_parts, upper_parts = [grid_cross], [grid_peaks], [grid_upper]
    failed = np.zeros(p_lo.size, dtype=bool)
    fields = (iv.a, iv.b, iv.Fa, iv.F1a, iv.F2a, iv.Fb, iv.F1b, iv.F2b)
    per_row = (model.mu, model.c, model.absc, model.d2, L2, zero_dc, x_peak_max)
    compiled = kernels.bisect_fm(
        iv.s, fields, per_row, p_lo, failed, _SLACK, _TINY_REL, _MAX_ROUNDS
    )
    if compiled is not None:  # every round in one C call: the same brackets, in order
        cross_iv, peak_iv, peak_upper, p_lo, failed = compiled
        cross_parts.append(_Intervals(*cross_iv))
        peak_parts.append(_Intervals(*peak_iv))
        upper_parts.append(peak_upper)
        iv = iv.select(slice(0, 0))
    for _round in range(_MAX_ROUNDS):
        if iv.s.size == 0:
            break
        mid = _bisect_point(iv.a, iv.b)
        stuck = ~((mid > iv.a) & (mid < iv.b))
        failed[iv.s[stuck]] = True
        keep = ~failed[iv.s]
        iv = iv.select(keep)
        mid = mid[keep]
        if iv.s.size == 0:
            break
        Fm, F1m, F2m = (v[:, 0] for v in _eval_rows(mid[:, None], model, iv.s))
        two = np.concatenate
        iv = _Intervals(
            s=two([iv.s, iv.s]),
            a=two([iv.a, mid]),
            b=two([mid, iv.b]),
            Fa=two([iv.Fa, Fm]),
            F1a=two([iv.F1a, F1m]),
            F2a=two([iv.F2a, F2m]),
            Fb=two([Fm, iv.Fb]),
            F1b=two([F1m, iv.F1b]),
            F2b=two([F2m, iv.F2b]),
        )
        s = iv.s
        col = (iv.a, iv.b, iv.Fa, iv.F1a, iv.F2a, iv.Fb, iv.F1b, iv.F2b)
        ends = tuple(v[:, None] for v in col)
        cross_ok, peak_ok, cross_i, has_max, up_i, fmax = (
            v[:, 0] for v in _certify(ends, model, s, L2, zero_dc, x_peak_max)
        )
        np.maximum.at(p_lo, s[has_max], fmax[has_max])
        low = up_i <= p_lo[s]
        ok_i = cross_ok & (peak_ok | low)
        cross_parts.append(iv.select(ok_i & cross_i))
        sel = ok_i & has_max & ~low
        peak_parts.append(iv.select(sel))
        upper_parts.append(up_i[sel])
        iv = iv.select(~ok_i)
    failed[iv.s] = True
    cross = _Intervals.concat(cross_parts)
    peaks = _Intervals.concat(peak_parts)
    # with the final p_lo, drop brackets that cannot hold the largest maximum
    keep_pk = ~failed[peaks.s] & (np.concatenate(upper_parts) >= p_lo[peaks.s])
    return cross.select(~failed[cross.s]), peaks.select(keep_pk), failed


def _certify(
    ends: tuple[_F, ...], model: _Model, rows: slice | _I, L2: _F, zero_dc: _B, x_peak_max: _F
) -> tuple[NDArray, ...]:
    """Certificates of intervals ``[a, b]`` (K, M) of the samples ``rows`` (docs/batch-metrics.md).

    ``ends`` is ``(a, b, F_a, F'_a, F''_a, F_b, F'_b, F''_b)``; ``L2, zero_dc, x_peak_max`` are
    per sample of the whole stack, like ``model``. Returns, per
    interval: ``cross_ok`` (no crossing, or exactly as many as the end signs say),
    ``peak_ok`` (no maximum, or at most one; the value test against the best maximum is left
    to the caller), ``is_cross`` (a crossing bracket), ``has_max`` (``F'`` goes from + to −
    and the interval is not flat to 1e-10), ``upper`` (an upper bound of ``F`` on it) and
    ``fmax`` (the larger end value).
    """
    if kernels.available() and model.mu.shape[1] <= kernels.MAX_TERMS:  # bit-identical, fused
        per_model = (model.mu, model.absc, model.d2, L2, zero_dc, x_peak_max)
        if isinstance(rows, slice):  # a block of samples: views, row i is model i
            return kernels.certify_fm(ends, *(v[rows] for v in per_model), _SLACK, _TINY_REL)
        return kernels.certify_fm(ends, *per_model, _SLACK, _TINY_REL, rows=rows)
    a, b, Fa, F1a, F2a, Fb, F1b, F2b = ends
    mu, absc = model.mu[rows], model.absc[rows]
    d2, L2, zero_dc, x_peak_max = (v[rows, None] for v in (model.d2, L2, zero_dc, x_peak_max))
    S1, S2, S3, S4, S5, _ = interval_sums(a, b, mu, absc, highest=6, exact_tail=True)
    finite = np.isfinite(b)
    with np.errstate(invalid="ignore"):
        h2 = np.where(finite, 0.25 * (b - a) ** 2, 0.0)
    slack0 = _SLACK * (d2 + S1)
    E0 = np.where(finite, h2 * S3 + slack0, np.inf)
    E1 = np.where(finite, 3.0 * h2 * S4 + _SLACK * S2, np.inf)
    E2 = np.where(finite, 12.0 * h2 * S5 + _SLACK * S3, np.inf)

    sA = Fa - L2
    sB = Fb - L2
    nocross = ((sA * sB > 0.0) & (np.minimum(np.abs(sA), np.abs(sB)) > E0)) | (
        np.abs(L2 - d2) > S1 + slack0
    )
    mono = (F1a * F1b > 0.0) & (np.minimum(np.abs(F1a), np.abs(F1b)) > E1)
    single = (F2a * F2b > 0.0) & (np.minimum(np.abs(F2a), np.abs(F2b)) > E2)
    fmax = np.maximum(Fa, Fb)
    upper = np.minimum(fmax + E0, d2 + S1 + slack0)
    tiny = (np.abs(Fb - Fa) + 2.0 * E0) <= _TINY_REL * np.abs(fmax)
    above = a >= x_peak_max
    peak_ok = mono | single | tiny | above
    cross_ok = nocross | mono | zero_dc
    is_cross = (sA * sB <= 0.0) & (sA != sB) & ~zero_dc
    # a maximum rising < 1e-10 relative above its surroundings is not a peak
    has_max = (F1a > 0.0) & (F1b <= 0.0) & ~above & ~tiny
    return cross_ok, peak_ok, is_cross, has_max, upper, fmax


def _first_last(cross: _Intervals) -> tuple[_I, _I]:
    """Indices of the lowest and highest crossing bracket of each sample that has one."""
    o1 = np.lexsort((cross.a, cross.s))
    s1 = cross.s[o1]
    head = np.r_[True, s1[1:] != s1[:-1]]
    first = o1[head]
    o2 = np.lexsort((-cross.b, cross.s))
    s2 = cross.s[o2]
    head2 = np.r_[True, s2[1:] != s2[:-1]]
    last = o2[head2]
    return first, last


def _crossing_start(br: _Intervals, L2: _F) -> tuple[_F, _F, _F, _F, _F]:
    """``lo, hi``, ``F − L2`` at lo, ``log L2`` and the start of :func:`_refine_crossings`."""
    lo = br.a.copy()
    hi = br.b.copy()
    flo = br.Fa - L2  # sign at lo
    logL2 = np.log(L2)
    # start: interpolation of log F in log x where possible, else the bracket's middle
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.log(L2 / br.Fa) / np.log(br.Fb / br.Fa)
        x = np.where(
            (lo > 0.0) & np.isfinite(hi) & np.isfinite(t) & (t > 0) & (t < 1),
            lo * (hi / lo) ** t,
            np.nan,
        )
    x = np.where(np.isnan(x), _bisect_point(lo, hi), x)
    return lo, hi, flo, logL2, x


def _refine_crossings_compiled(br: _Intervals, model: _Model, L2: _F) -> _F:
    """:func:`_refine_crossings` with each iteration's bookkeeping in C (``L2`` per sample)."""
    l2 = L2[br.s]
    lo, hi, flo, logL2, x = _crossing_start(br, l2)
    s = np.ascontiguousarray(br.s, dtype=np.int64)
    brackets = (s, x, lo, hi, flo, l2)
    per_model = tuple(np.ascontiguousarray(v) for v in (model.mu, model.c, model.d2))
    idx = np.arange(s.size, dtype=np.int64)
    xi, F, F1 = (np.empty(s.size) for _ in range(3))
    for _ in range(_NEWTON_ITERS):
        if idx.size == 0:
            break
        n = idx.size
        steps = (xi[:n], F[:n], F1[:n], xi[:n])
        kernels.fm_cross_step(0, idx, brackets, per_model, steps, _NEWTON_RTOL)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = -(np.log(F[:n]) - logL2[idx]) * F[:n] / (xi[:n] * F1[:n])  # in log x
            xn = xi[:n] * np.exp(step)
        idx = kernels.fm_cross_step(1, idx, brackets, per_model, (*steps[:3], xn), _NEWTON_RTOL)
    return x


def _refine_crossings(br: _Intervals, model: _Model, L2: _F) -> _F:
    """Roots of ``F(x) = L2`` in monotone brackets: Newton on ``log F`` in ``log x``."""
    lo, hi, flo, logL2, x = _crossing_start(br, L2)

    def update(idx: _I, xi: NDArray, F: NDArray, F1: NDArray, _: NDArray) -> tuple:
        g = F - L2[idx]
        same = np.sign(g) == np.sign(flo[idx])
        lo[idx] = np.where(same, xi, lo[idx])
        hi[idx] = np.where(same, hi[idx], xi)
        flo[idx] = np.where(same, g, flo[idx])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = -(np.log(F) - logL2[idx]) * F / (xi * F1)  # Newton step in log x
            xn = xi * np.exp(step)
        inside = np.isfinite(xn) & (F > 0.0) & (xn > lo[idx]) & (xn < hi[idx])
        return xn, inside, (np.abs(xn - xi) <= _NEWTON_RTOL * xi) | (g == 0.0)

    _newton(x, lo, hi, np.ones(lo.size, dtype=bool), model, update)
    return x


def _refine_peaks(br: _Intervals, model: _Model) -> tuple[_F, _F]:
    """Maxima of ``F`` in brackets where ``F'`` goes from + to −: Newton on ``F'``."""
    lo = br.a.copy()
    hi = br.b.copy()
    f1lo = br.F1a.copy()
    f1hi = br.F1b.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        x = lo - f1lo * (hi - lo) / (f1hi - f1lo)  # secant start
    x = np.where(np.isfinite(x) & (x > lo) & (x < hi), x, _bisect_point(lo, hi))
    x = np.where(f1hi == 0.0, hi, x)

    def update(idx: _I, xi: NDArray, _: NDArray, F1: NDArray, F2: NDArray) -> tuple:
        pos = F1 > 0.0
        lo[idx] = np.where(pos, xi, lo[idx])
        hi[idx] = np.where(pos, hi[idx], xi)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = xi - F1 / F2
        inside = np.isfinite(xn) & (xn > lo[idx]) & (xn < hi[idx])
        return xn, inside, (np.abs(xn - xi) <= _NEWTON_RTOL * xi) | (F1 == 0.0)

    _newton(x, lo, hi, f1hi != 0.0, model, update)
    F, _, _ = _eval_points(x[:, None], model.mu, model.c, model.d2)
    return x, F[:, 0]


def _newton(
    x: _F, lo: _F, hi: _F, active: _B, model: _Model, update: Callable[..., tuple[NDArray, _B, _B]]
) -> None:
    """Safeguarded Newton iterations on ``x`` in place, for the rows still ``active``.

    ``update(idx, x_idx, F, F', F'')`` narrows the brackets ``lo, hi`` of the rows ``idx`` and
    returns the Newton point, whether it lies inside its bracket and whether the row converged.
    A row takes the Newton point where it stays inside, else the bracket's middle (its current
    point once converged outside); rows that converged or whose bracket closed to
    ``_NEWTON_RTOL`` leave ``active``.
    """
    for _ in range(_NEWTON_ITERS):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        xi = x[idx]
        F, F1, F2 = (v[:, 0] for v in _eval_rows(xi[:, None], model, idx))
        xn, inside, conv = update(idx, xi, F, F1, F2)
        x[idx] = np.where(
            conv,
            np.where(inside, xn, xi),
            np.where(inside, xn, _bisect_point(lo[idx], hi[idx])),
        )
        done = conv | ((hi[idx] - lo[idx]) <= _NEWTON_RTOL * hi[idx])
        active[idx[done]] = False


def _bisect_point(lo: _F, hi: _F) -> _F:
    """Middle of ``[lo, hi]``: geometric when ``lo > 0``, else ``hi/16``; ``100 lo`` if hi = ∞."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.where(np.isinf(hi), 100.0 * lo, np.where(lo > 0.0, np.sqrt(lo * hi), hi / 16.0))


# --------------------------------------------------------------------------------------------
# robust path: direct solves on a dense grid
# --------------------------------------------------------------------------------------------


@one_blas_thread
def robust_sample(A: _F, B: _F, C: _F, D: float, level_sq: float) -> dict[str, float | bool]:
    """Metrics of one stable sample by direct complex solves (dense grid + brentq)."""
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    eye = np.eye(n)
    xdc = np.linalg.solve(A, B)  # A is nonsingular: the sample is stable
    dc = float(D - C @ xdc)
    out: dict[str, float | bool] = {"dc_gain": dc}
    scale = abs(D) + float(np.abs(C) @ np.abs(xdc))
    zero_dc = abs(dc) <= 1e-12 * scale
    F0 = dc * dc
    L2 = 0.0 if zero_dc else F0 * level_sq

    def g_and_dg(w: _F) -> tuple[NDArray, NDArray]:
        M = 1j * w[:, None, None] * eye - A
        y1 = np.linalg.solve(M, np.broadcast_to(B, (w.size, n))[:, :, None])
        y2 = np.linalg.solve(M, y1)
        G = D + np.einsum("j,kj->k", C, y1[:, :, 0])
        dG = -1j * np.einsum("j,kj->k", C, y2[:, :, 0])
        return G, dG

    def F_of(w: float) -> float:
        G, _ = g_and_dg(np.array([w]))
        return float(abs(G[0]) ** 2)

    def dF_of(w: float) -> float:
        G, dG = g_and_dg(np.array([w]))
        return float(2.0 * np.real(np.conj(G[0]) * dG[0]))

    wn = np.abs(lam)
    wn = wn[wn > 0]
    w_min, w_max = float(wn.min()), float(wn.max())
    parts = [np.logspace(np.log10(1e-3 * w_min), np.log10(1e3 * w_max), 4000)]
    for p in lam[lam.imag > 0]:
        sig = max(-p.real, 1e-12 * abs(p))
        parts.append(p.imag + sig * np.linspace(-8.0, 8.0, 65))
        wp2 = p.imag**2 - p.real**2
        if wp2 > 0:
            parts.append(np.array([np.sqrt(wp2)]))
    w = np.unique(np.concatenate(parts))
    w = w[w > 0]
    G, dG = g_and_dg(w)
    F = np.abs(G) ** 2
    dF = 2.0 * np.real(np.conj(G) * dG)

    bw = ubw = float("inf")
    if not zero_dc:
        s = np.concatenate([[F0 - L2], F - L2])
        wx = np.concatenate([[0.0], w])
        # extend the grid until |G| is below the line for good or |D| is above it
        while D * D < L2 and s[-1] >= 0.0 and wx[-1] < 1e12 * w_max:
            wx = np.append(wx, wx[-1] * 10.0)
            s = np.append(s, F_of(wx[-1]) - L2)
        chg = np.flatnonzero(np.sign(s[:-1]) != np.sign(s[1:]))
        if chg.size:
            bw = _grid_root(lambda v: F_of(v) - L2, wx, int(chg[0]))
            if D * D < L2:
                ubw = _grid_root(lambda v: F_of(v) - L2, wx, int(chg[-1]))
        out["bandwidth_hz"] = bw / _TWO_PI
        out["upper_bandwidth_hz"] = ubw / _TWO_PI if D * D < L2 else float("inf")
    else:
        out["bandwidth_hz"] = float("nan")
        out["upper_bandwidth_hz"] = float("nan")

    in_range = w[:-1] <= _PEAK_RANGE * w_max
    ups = np.flatnonzero((dF[:-1] > 0.0) & (dF[1:] <= 0.0) & in_range)
    best_w, best_F = float("nan"), -float("inf")
    for i in ups:
        near = F[max(i - 1, 0) : i + 3]
        if near.max() - near.min() <= _TINY_REL * near.max():
            continue  # flat to rounding: not a peak (as in the certified path)
        wp = w[i + 1] if dF[i + 1] == 0.0 else _grid_root(dF_of, w, int(i))
        Fp = F_of(wp)
        if Fp > best_F:
            best_w, best_F = wp, Fp
    has_peak = bool(np.isfinite(best_w))
    out["has_peak"] = has_peak
    out["peak_hz"] = best_w / _TWO_PI if has_peak else float("nan")
    if not has_peak:
        out["peak_db"] = 0.0
    elif zero_dc:
        out["peak_db"] = float("nan")
    else:
        out["peak_db"] = float(10.0 * np.log10(best_F / F0))
    return out


def _grid_root(f: Callable[[float], float], grid: _F, i: int) -> float:
    """Root of ``f`` bracketed by ``grid[i], grid[i + 1]`` (widened if rounding disagrees)."""
    for k in range(4):
        lo, hi = grid[max(i - k, 0)], grid[min(i + 1 + k, grid.size - 1)]
        flo, fhi = f(lo), f(hi)
        if flo == 0.0:
            return float(lo)
        if fhi == 0.0:
            return float(hi)
        if np.sign(flo) != np.sign(fhi):
            return float(brentq(f, lo, hi, xtol=1e-300, rtol=4 * _EPS))
    return float(0.5 * (grid[i] + grid[i + 1]))  # f is zero to rounding across the bracket
