"""The one modal core: eigen-decomposition, residues, G(jω), phase from DC, certified bounds.

Every batched evaluator (:mod:`.batch_metrics`, :class:`~.batch.BatchEvaluator`, the sweep's
:class:`~swashlab.design.robustness.sweep.SweepEvaluator`) decomposes a stack of closed loops
once with :class:`ModalStack` and evaluates ``G(jω) = d + Σ r_k/(jω − λ_k)`` from it, with the
stability test and conditioning rule of :mod:`.stability`. The bounds of :func:`interval_sums`
certify the −3 dB crossings and peaks of :mod:`.batch_metrics` and the gain crossovers of
:func:`phase_margins_from_t`. The derivation is in ``docs/batch-metrics.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from swashlab.design.analysis import eigen, kernels, stability
from swashlab.design.analysis.arrays import BoolArray as _B
from swashlab.design.analysis.arrays import ComplexArray as _C
from swashlab.design.analysis.arrays import FloatArray as _F
from swashlab.design.analysis.arrays import IndexArray as _I

__all__ = [
    "ModalStack",
    "batched_inverse",
    "dc_gain",
    "dc_gain_direct",
    "direct_response",
    "interval_sums",
    "pair_terms",
    "phase_from_dc",
    "phase_margins_from_t",
    "residues",
]


def batched_inverse(v: _C) -> tuple[_C, _B]:
    """Inverse of each matrix of a stack; ``good`` is False where a matrix is singular."""
    good = np.ones(v.shape[0], dtype=bool)
    try:
        return np.linalg.inv(v), good
    except np.linalg.LinAlgError:
        v_inv = np.zeros_like(v)
        for i in range(v.shape[0]):
            try:
                v_inv[i] = np.linalg.inv(v[i])
            except np.linalg.LinAlgError:
                good[i] = False
        return v_inv, good


def residues(v: _C, v_inv: _C, b: _F, c: _F) -> _C:
    """Residues ``r_k = (c v_k)(w_k b)`` of ``G(s) = d + Σ r_k/(s − λ_k)``.

    ``v, v_inv`` (N, n, n), ``b`` (N, n); ``c`` (N, n) for one output (residues (N, n)) or
    (N, m, n) for m outputs sharing the decomposition (residues (N, m, n), one stacked matmul).
    """
    real = not (np.iscomplexobj(b) or np.iscomplexobj(c))
    if real and kernels.modal_available() and v.shape[-1] <= kernels.MAX_TERMS:  # one C pass
        r = kernels.residues(v, v_inv, b, c[:, None, :] if c.ndim == 2 else c)
        return r[:, 0, :] if c.ndim == 2 else r
    if c.ndim == 2:
        return np.einsum("ij,ijk->ik", c, v) * np.einsum("ijk,ik->ij", v_inv, b)
    wb = (v_inv @ b[:, :, None])[:, :, 0]
    return (c @ v) * wb[:, None, :]


class ModalStack:
    """Eigen-decomposition of a stack of state matrices ``a`` (N, n, n), with its verdicts.

    Attributes: ``lam`` (N, n) poles [rad/s], ``v`` and ``v_inv`` the eigenvectors and their
    inverse, ``max_real_pole`` [rad/s], ``stable`` (:func:`~.stability.stable_poles`),
    ``modal_ok`` (certified metrics from the modal form: κ not certainly above
    :data:`~.stability.MODAL_KAPPA_MAX`) and ``direct`` (single G(jω) values by direct solves:
    κ not certainly below :data:`~.stability.RESPONSE_KAPPA_MAX`), from
    :func:`~.stability.condition_bounds` (a singular ``v`` counts as κ = inf).
    """

    def __init__(self, a: _F) -> None:
        self.a = a
        self.lam, self.v = eigen.eig(a) or np.linalg.eig(a)
        n = a.shape[-1]
        if np.isrealobj(a) and 0 < n <= 64 and kernels.modal_available():
            # V⁻¹ through the real form of the eigenvectors (one C pass, with ‖V‖_F‖V⁻¹‖_F)
            self.v_inv, status, f_v, f_inv = kernels.modal_inverse(self.lam, self.v)
            high = f_v * f_inv
            low = high / n
            rest = np.flatnonzero(status == 2)
            if rest.size:
                self.v_inv[rest], good = batched_inverse(self.v[rest])
                lo, hi = np.full(rest.size, np.inf), np.full(rest.size, np.inf)
                lo[good], hi[good] = stability.condition_bounds(
                    self.v[rest][good], self.v_inv[rest][good]
                )
                low[rest], high[rest] = lo, hi
        else:
            self.v_inv, good = batched_inverse(self.v)
            low, high = np.full(a.shape[0], np.inf), np.full(a.shape[0], np.inf)
            if good.all():
                low, high = stability.condition_bounds(self.v, self.v_inv)
            else:
                low[good], high[good] = stability.condition_bounds(self.v[good], self.v_inv[good])
        self.max_real_pole = self.lam.real.max(axis=1)
        self.stable = stability.stable_poles(self.lam)
        self.modal_ok = low <= stability.MODAL_KAPPA_MAX
        self.direct = ~(high < stability.RESPONSE_KAPPA_MAX)

    def residues(self, b: _F, c: _F, rows: slice | NDArray = slice(None)) -> _C:
        """:func:`residues` of the samples ``rows`` (``b``, ``c`` are full stacks)."""
        return residues(self.v[rows], self.v_inv[rows], b[rows], c[rows])

    def response(self, r: _C, b: _F, c: _F, d: _F, w: _F) -> _C:
        """G(jw) of one output (residues ``r`` (N, n), ``b``, ``c`` (N, n), ``d`` (N,)) for w of
        shape (N,) or (N, m) [rad/s]; direct solves for the samples flagged ``direct``."""
        w2 = w if w.ndim == 2 else w[:, None]
        if kernels.available() and r.shape[1] <= kernels.MAX_TERMS:  # the same sums in C
            g = kernels.g_neg(-(1j * w2), self.lam, r, d)
        else:
            g = d[:, None] + np.sum(
                r[:, None, :] / (1j * w2[:, :, None] - self.lam[:, None, :]), axis=2
            )
        idx = np.flatnonzero(self.direct)
        for j in range(w2.shape[1]) if idx.size else ():
            g[idx, j] = direct_response(self.a[idx], b[idx], c[idx], d[idx], w2[idx, j])
        return g if w.ndim == 2 else g[:, 0]


def direct_response(a: _F, b: _F, c: _F, d: _F, w: _F) -> _C:
    """G(jw) per sample by direct solves: a (N,n,n), b (N,n), c (N,n), d (N,), w (N,) rad/s."""
    n = a.shape[1]
    m = 1j * w[:, None, None] * np.eye(n) - a
    x = np.linalg.solve(m, b[:, :, None].astype(complex))[:, :, 0]
    return np.einsum("ij,ij->i", c, x) + d


def phase_from_dc(modal: ModalStack, r: _C, b: _F, c: _F, d: _F, dc: _F, f_hz: float = 10.0) -> _F:
    """Phase at ``f_hz`` relative to the sign of the DC gain ``dc`` [deg], continuous from DC.

    G is unwrapped along 80 log-spaced points from 1e-3 rad/s to ``f_hz``; rows whose ``dc`` is
    0 or not finite are read against +1 (the caller masks unstable rows).
    """
    n = b.shape[0]
    grid = np.tile(2 * np.pi * np.logspace(-3, math.log10(f_hz), 80), (n, 1))
    sign = np.where(np.isfinite(dc) & (dc != 0), np.sign(dc), 1.0)
    g = modal.response(r, b, c, d, grid) * sign[:, None]
    return np.degrees(np.unwrap(np.angle(g), axis=1)[:, -1])


def dc_gain(a: _F, b: _F, c: _F, d: _F) -> _F:
    """``d − c a⁻¹ b`` per sample of a stack (nan where a is singular)."""
    try:
        return d - np.einsum("ij,ij->i", c, np.linalg.solve(a, b[:, :, None])[:, :, 0])
    except np.linalg.LinAlgError:
        out = np.full(a.shape[0], np.nan)
        for i in range(a.shape[0]):
            out[i] = dc_gain_direct(a[i], b[i], c[i], float(d[i]))
        return out


def dc_gain_direct(a: _F, b: _F, c: _F, d: float) -> float:
    """``d − c a⁻¹ b`` of one system by a direct solve (``nan`` when a is singular)."""
    try:
        return float(d - c @ np.linalg.solve(a, b))
    except np.linalg.LinAlgError:
        return float("nan")


def interval_sums(
    a: _F, b: _F, mu: _C, absc: _F, *, highest: int = 4, exact_tail: bool = False
) -> tuple[_F, ...]:
    """``S_1 … S_highest`` with ``S_m = Σ_k |c_k|/dist(μ_k, [a, b])^m`` for intervals (K, M).

    The bounds behind every certificate (``docs/batch-metrics.md``): ``|F^(p)| ≤ p!·S_(p+1)`` on
    ``[a, b]`` for ``F(x) = e + Re Σ c_k/(x − μ_k)``. ``mu, absc`` are (K, m); ``b`` may be inf
    (a tail). Only the even sums are formed; the odd ones are bounded by Cauchy–Schwarz,
    ``S_(2j+1) ≤ √(S_2j S_(2j+2))`` with ``S_0 = Σ|c_k|``; ``exact_tail`` forms ``S_1`` exactly
    on the tails. ``highest`` is 4 or 6.
    """
    mur, mui = mu.real, mu.imag
    if kernels.available():  # the same loop compiled (bit-identical)
        even = kernels.interval_even_sums(a, b, mu, absc, highest // 2)
    else:
        even = _even_sums(a, b, mur, mui, absc, highest // 2)
    s2, s4 = even[0], even[1]
    s1 = np.sqrt(absc.sum(axis=1, keepdims=True) * s2)
    if exact_tail:
        finite = np.isfinite(b)
        if not finite.all():
            rows, cols = np.nonzero(~finite)
            gap = np.maximum(a[rows, cols][:, None] - mur[rows], 0.0)
            s1[rows, cols] = np.sum(absc[rows] / np.sqrt(gap * gap + mui[rows] ** 2), axis=1)
    out = (s1, s2, np.sqrt(s2 * s4), s4)
    if highest == 6:
        out += (np.sqrt(s4 * even[2]), even[2])
    return out


def _even_sums(a: _F, b: _F, mur: _F, mui: _F, absc: _F, count: int) -> list[_F]:
    """``Σ_k |c_k|/d_k^(2j)``, j = 1 … count, with d_k the distance from μ_k to [a, b]."""
    even = [np.zeros_like(a) for _ in range(count)]
    for k in range(mur.shape[1]):
        p = mur[:, k : k + 1]
        with np.errstate(invalid="ignore"):
            dx = np.maximum(np.maximum(a - p, p - b), 0.0)  # distance to the segment, along x
        dx *= dx
        dx += mui[:, k : k + 1] ** 2
        inv_d2 = np.reciprocal(dx, out=dx)  # 1/d_k²
        t = absc[:, k : k + 1] * inv_d2
        for j, s in enumerate(even):
            if j:
                t *= inv_d2
            s += t
    return even


# --- gain crossovers from the closed loop ----------------------------------------------------

_XLOCAL = np.array([-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0])
_FAR = np.array([1e-4, 1e-2, 0.3, 3.0, 30.0, 1e3])  # far points: × w_lo (3), × w_hi (3)
_XCOARSE = 16
_NEWTON_RTOL = 1e-13
_NEWTON_STEPS = 60
_ROUNDS = 48
_SLACK = 64.0 * np.finfo(float).eps  # rounding slack of the certificates


def _h(x: _F, mu: _C, c: _C, e: _F) -> tuple[_F, _F]:
    """h = e + Re Σ c_k/(x − μ_k) and dh/dx at ``x`` (K, M) for models ``mu, c`` (K, m).

    In real arithmetic (as ``batch_metrics._eval_points``): with x − μ_k = u − jq and
    c_k = α + jβ, Re(c/(x − μ)) = (αu − βq)/(u² + q²) and
    Re(c/(x − μ)²) = (α(u² − q²) − 2βuq)/(u² + q²)².
    """
    if kernels.available() and (x.shape[1] > 1 or mu.shape[1] <= kernels.MAX_TERMS):
        return kernels.h_points(x, mu, c, e)
    mur, mui, cr, ci = mu.real, mu.imag, c.real, c.imag
    if x.shape[1] == 1:  # one point per model: vectorise over the terms instead
        u = x - mur
        inv = 1.0 / (u * u + mui * mui)
        h = e + ((cr * u - ci * mui) * inv).sum(axis=1)
        dh = -((cr * (u * u - mui * mui) - 2.0 * ci * u * mui) * (inv * inv)).sum(axis=1)
        return h[:, None], dh[:, None]
    h = np.empty_like(x)
    h[...] = e[:, None]
    dh = np.zeros_like(x)
    for k in range(mu.shape[1]):
        sl = slice(k, k + 1)
        q = mui[:, sl]
        al, bq = cr[:, sl], ci[:, sl] * q
        u = x - mur[:, sl]
        u2 = u * u
        inv = 1.0 / (u2 + q * q)
        au = al * u
        h += (au - bq) * inv
        dh -= (au * u - al * q * q - 2.0 * bq * u) * (inv * inv)
    return h, dh


def _h_rows(x: _F, mu: _C, c: _C, e: _F, rows: _I) -> tuple[_F, _F]:
    """:func:`_h` at ``x`` (K, M), row i on the model ``rows[i]`` of ``mu, c, e``."""
    if kernels.available() and (x.shape[1] > 1 or mu.shape[1] <= kernels.MAX_TERMS):
        return kernels.h_points(x, mu, c, e, rows=rows)
    return _h(x, mu[rows], c[rows], e[rows])


def _certify(
    a: _F, b: _F, ha: _F, hb: _F, da: _F, db: _F, mu: _C, absc: _F, e: _F
) -> tuple[_B, _B]:
    """(no crossing, exactly one crossing) on intervals [a, b] of h (rigorous bounds)."""
    if kernels.available() and mu.shape[1] <= kernels.MAX_TERMS:  # bit-identical, fused
        return kernels.certify_h(a, b, ha, hb, da, db, mu, absc, e, _SLACK)
    return _certify_numpy(a, b, ha, hb, da, db, mu, absc, e)


def _certify_numpy(
    a: _F, b: _F, ha: _F, hb: _F, da: _F, db: _F, mu: _C, absc: _F, e: _F
) -> tuple[_B, _B]:
    """:func:`_certify` in numpy (without a C compiler)."""
    finite = np.isfinite(b)
    s1, s2, s3, s4 = interval_sums(a, b, mu, absc)
    hw = np.where(finite, 0.5 * (b - a), 0.0)
    slack0 = _SLACK * (np.abs(e)[:, None] + s1)
    e0 = hw * hw * s3 + slack0
    e1 = 3.0 * hw * hw * s4 + _SLACK * s2
    same = (ha > 0) == (hb > 0)
    none = same & (np.minimum(np.abs(ha), np.abs(hb)) > e0) & (ha != 0) & (hb != 0)
    one = (ha * hb < 0) & ((da > 0) == (db > 0)) & (np.minimum(np.abs(da), np.abs(db)) > e1)
    # the tail [x_last, ∞): |h − e| <= S1 there
    tail = ~finite & (np.abs(e)[:, None] > s1 + slack0) & ((ha > 0) == (e[:, None] > 0))
    return np.where(finite, none, tail), np.where(finite, one, False)


def pair_terms(lam: _C) -> tuple[_I, _B, _B]:
    """Which poles of each row make the terms of a sum over μ = −λ²: (indices, valid, local).

    One term per real pole and per conjugate pair (the member with Im λ > 0, weight 2); modes
    with a feature inside x = ω² > 0 (Re μ > 0, i.e. ζ < 1/√2) first — ``local`` marks them
    in the first ``local.shape[1]`` columns —, then the other kept ones, then padding
    (``valid`` False).
    """
    compiled = kernels.pair_terms(lam)
    if compiled is not None:  # the same indices from one C pass
        return compiled[0], compiled[1], compiled[2]
    keep = lam.imag >= 0.0
    peaky = (lam.imag > 0.0) & (lam.imag**2 > lam.real**2)
    order = np.argsort(np.where(peaky, 0, np.where(keep, 1, 2)), axis=1, kind="stable")
    sel = order[:, : int(keep.sum(axis=1).max())]
    local = np.take_along_axis(peaky, sel[:, : int(peaky.sum(axis=1).max())], axis=1)
    return sel, np.take_along_axis(keep, sel, axis=1), local


def phase_margins_from_t(lam: _C, r: _C, dd: _F) -> tuple[_F, _B]:
    """Phase margins (deg, smallest |PM|; inf without a crossover) and the failed samples.

    ``T(jω) = dd + Σ_k r_k/(jω − λ_k)`` per sample (poles ``lam`` and residues ``r``, (K, n);
    feedthrough ``dd``, (K,)) is the closed-loop transfer from a disturbance at the loop break;
    the loop gain is L = −T/(1 + T). Every gain crossover (|L| = 1, i.e. Re T = −1/2) is
    bracketed with certified bounds and refined by Newton; samples whose brackets do not settle
    are flagged in the boolean ``failed`` array for the caller's exact fallback.
    """
    K = lam.shape[0]
    compiled = kernels.pair_terms(lam, lam, r)
    if compiled is not None:  # the indices and the poles and residues taken there, in C
        _, valid, local, (lk, rk) = compiled
    else:
        sel, valid, local = pair_terms(lam)
        lk = np.take_along_axis(lam, sel, axis=1)
        rk = np.take_along_axis(r, sel, axis=1)
    m_loc = local.shape[1]
    weight = np.where(lk.imag > 0.0, 2.0, 1.0)
    c = np.where(valid, -weight * lk * rk, 0.0)  # Re T(jω) = dd + Σ Re c_k/(ω² − μ_k)
    mu = np.where(valid, -(lk * lk), -1.0 + 0.0j)
    absc = np.abs(c)
    e = dd + 0.5

    # grid in x = ω² (as batch_metrics: coarse log points, far points, each mode's peak region)
    wn = np.where(valid, np.abs(lk), np.nan)
    w_lo, w_hi = 0.1 * np.nanmin(wn, axis=1), 3.0 * np.nanmax(wn, axis=1)
    coarse = w_lo[:, None] * (w_hi / w_lo)[:, None] ** np.linspace(0.0, 1.0, _XCOARSE)[None, :]
    compiled = kernels.pm_crossings(
        (mu, c, absc, e, local),
        (coarse, w_lo, w_hi, _FAR, _XLOCAL),
        (lam, r, dd),
        _SLACK,
        _ROUNDS,
        _NEWTON_RTOL,
        _NEWTON_STEPS,
    )
    if compiled is not None:  # the grid, certificates, bisection, Newton and T(jω) in one call
        fs, t, failed = compiled
        return _smallest_margins(K, fs, t), failed
    far = np.concatenate([w_lo[:, None] * _FAR[:3], w_hi[:, None] * _FAR[3:]], axis=1)
    mur, mui = mu.real[:, :m_loc, None], np.abs(mu.imag)[:, :m_loc, None]
    xloc = mur + _XLOCAL[None, None, :] * mui
    xloc = np.where(local[:, :, None] & (xloc > 0.0), xloc, 0.0).reshape(K, -1)
    x = np.sort(np.concatenate([np.zeros((K, 1)), far**2, coarse**2, xloc], axis=1), axis=1)
    hx, dx = _h(x, mu, c, e)
    inf = np.full((K, 1), np.inf)
    zero = np.zeros((K, 1))
    a, b = x, np.concatenate([x[:, 1:], inf], axis=1)
    ha, hb = hx, np.concatenate([hx[:, 1:], zero], axis=1)
    da, db = dx, np.concatenate([dx[:, 1:], zero], axis=1)
    none, one = _certify(a, b, ha, hb, da, db, mu, absc, e)
    s = np.broadcast_to(np.arange(K)[:, None], x.shape)
    found = [(s[one], a[one], b[one], ha[one], hb[one])]
    todo = ~(none | one)
    s, a, b, ha, hb, da, db = (v[todo] for v in (s, a, b, ha, hb, da, db))
    failed = np.zeros(K, dtype=bool)
    compiled = kernels.bisect_h(s, (a, b, ha, hb, da, db), mu, c, absc, e, _SLACK, _ROUNDS)
    if compiled is not None:  # every round in one C call: the same brackets, in order
        brackets, failed = compiled
        found.append(brackets)
        s = s[:0]
    for _ in range(_ROUNDS):
        if not s.size:
            break
        with np.errstate(invalid="ignore", over="ignore"):
            mid = np.where(
                np.isinf(b),
                100.0 * np.maximum(a, 1e-300),
                np.where((a > 0) & (b > 4 * a), np.sqrt(a * b), 0.5 * (a + b)),
            )
        hm, dm = (v[:, 0] for v in _h_rows(mid[:, None], mu, c, e, s))
        s = np.concatenate([s, s])
        a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
        ha, hb = np.concatenate([ha, hm]), np.concatenate([hm, hb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
        ends = tuple(v[:, None] for v in (a, b, ha, hb, da, db))
        if kernels.available() and mu.shape[1] <= kernels.MAX_TERMS:  # models indexed in place
            none, one = kernels.certify_h(*ends, mu, absc, e, _SLACK, rows=s)
        else:
            none, one = _certify_numpy(*ends, mu[s], absc[s], e[s])
        none, one = none[:, 0], one[:, 0]
        found.append((s[one], a[one], b[one], ha[one], hb[one]))
        todo = ~(none | one)
        s, a, b, ha, hb, da, db = (v[todo] for v in (s, a, b, ha, hb, da, db))
    failed[np.unique(s)] = True

    fs, lo, hi, hlo, hhi = (np.concatenate(v) for v in zip(*found, strict=True))
    t = np.empty(0, dtype=complex)
    if fs.size:
        root = _newton(fs, lo, hi, hlo, hhi, mu, c, e)
        w = np.sqrt(root)
        if kernels.available() and lam.shape[1] <= kernels.MAX_TERMS:  # the same sum in C
            t = kernels.g_neg(-(1j * w[:, None]), lam[fs], r[fs], dd[fs])[:, 0]
        else:
            t = dd[fs] + np.sum(r[fs] / (1j * w[:, None] - lam[fs]), axis=1)
    return _smallest_margins(K, fs, t), failed


def _smallest_margins(K: int, fs: _I, t: _C) -> _F:
    """Per row the phase margin (deg) of smallest |PM| over its crossovers' T (inf without)."""
    loop = -t / (1.0 + t)
    value = np.mod(np.degrees(np.angle(loop)), 360.0) - 180.0
    compiled = kernels.smallest_abs(K, fs, value)
    if compiled is not None:  # the same choice without the sort
        return compiled
    pm = np.full(K, np.inf)
    if fs.size:
        order = np.lexsort((np.abs(value), fs))
        first = np.r_[True, fs[order][1:] != fs[order][:-1]]
        pm[fs[order][first]] = value[order][first]
    return pm


def _newton(
    s: _I, lo: _F, hi: _F, hlo: _F, hhi: _F, mu: _C, c: _C, e: _F, iterations: int = _NEWTON_STEPS
) -> _F:
    """The root of h in each certified bracket [lo, hi] (h monotone there): Newton steps from
    the secant point, bisection when a step leaves the bracket; relative step 1e-13 in x.
    A root leaves the iteration once converged (``s``: each bracket's model in ``mu, c, e``)."""
    lo, hi = lo.copy(), hi.copy()
    x = lo - hlo * (hi - lo) / (hhi - hlo)
    x = np.where((x > lo) & (x < hi), x, 0.5 * (lo + hi))
    active = np.arange(s.size)
    for _ in range(iterations):
        if not active.size:
            break
        xi, lo_i, hi_i = x[active], lo[active], hi[active]
        hx, dx = (v[:, 0] for v in _h_rows(xi[:, None], mu, c, e, s[active]))
        left = (hx > 0) == (hlo[active] > 0)
        lo_i = np.where(left, xi, lo_i)
        hi_i = np.where(left, hi_i, xi)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = xi - hx / dx
        new = np.where(np.isfinite(xn) & (xn >= lo_i) & (xn <= hi_i), xn, 0.5 * (lo_i + hi_i))
        new = np.where(hx == 0, xi, new)
        converged = (np.abs(new - xi) <= _NEWTON_RTOL * np.abs(new)) | (
            hi_i - lo_i <= _NEWTON_RTOL * hi_i
        )
        x[active], lo[active], hi[active] = new, lo_i, hi_i
        active = active[~converged]
    return x
