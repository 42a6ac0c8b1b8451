"""Modal-form frequency responses and certified gain crossovers, shared by the batched engines.

:class:`~swashlab.design.analysis.batch.BatchEvaluator` and the sweep's fast engine
(:class:`~swashlab.design.robustness.sweep.SweepEvaluator`) both evaluate G(jω) from a stack of
eigen-decompositions and fall back to :func:`direct_response` for ill-conditioned samples, and
both take the phase margin from the closed loop's poles and residues with
:func:`phase_margins_from_t`. Kept here so neither engine reaches into the other's internals.
"""

from __future__ import annotations

import numpy as np

__all__ = ["direct_response", "pair_terms", "phase_margins_from_t"]


def direct_response(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """G(jw) per sample by direct solves: a (N,n,n), b (N,n), c (N,n), d (N,), w (N,) rad/s."""
    n = a.shape[1]
    m = 1j * w[:, None, None] * np.eye(n) - a
    x = np.linalg.solve(m, b[:, :, None].astype(complex))[:, :, 0]
    return np.einsum("ij,ij->i", c, x) + d


# --- gain crossovers from the closed loop ----------------------------------------------------

_XLOCAL = np.array([-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0])
_XCOARSE = 16
_NEWTON_RTOL = 1e-13
_ROUNDS = 48
_SLACK = 64.0 * np.finfo(float).eps


def _h(x, mu, c, e):
    """h = e + Re Σ c_k/(x − μ_k) and dh/dx at ``x`` (K, M) for models ``mu, c`` (K, m).

    In real arithmetic (as ``batch_metrics._eval_points``): with x − μ_k = u − jq and
    c_k = α + jβ, Re(c/(x − μ)) = (αu − βq)/(u² + q²) and
    Re(c/(x − μ)²) = (α(u² − q²) − 2βuq)/(u² + q²)².
    """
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


def _bounds(a, b, mu, absc, s0):
    """S1..S4 = Σ|c_k|/dist(μ_k, [a, b])^m for intervals (K, M); b may be inf.

    S2 and S4 are summed; the odd ones bounded by Cauchy–Schwarz (S1 <= √(S0 S2),
    S3 <= √(S2 S4), S0 = Σ|c_k|), as batch_metrics does.
    """
    mur, q2 = mu.real, mu.imag**2
    if a.shape[1] == 1:  # one interval per model: vectorise over the terms instead
        with np.errstate(invalid="ignore"):
            dx = np.maximum(np.maximum(a - mur, mur - b), 0.0)
        inv = 1.0 / (dx * dx + q2)
        w = absc * inv
        s2, s4 = w.sum(axis=1)[:, None], (w * inv).sum(axis=1)[:, None]
        return np.sqrt(s0 * s2), s2, np.sqrt(s2 * s4), s4
    s2, s4 = np.zeros_like(a), np.zeros_like(a)
    for k in range(mu.shape[1]):
        sl = slice(k, k + 1)
        re = mur[:, sl]
        with np.errstate(invalid="ignore"):
            dx = np.maximum(np.maximum(a - re, re - b), 0.0)
        inv = 1.0 / (dx * dx + q2[:, sl])
        w = absc[:, sl] * inv
        s2 += w
        s4 += w * inv
    return np.sqrt(s0 * s2), s2, np.sqrt(s2 * s4), s4


def _certify(a, b, ha, hb, da, db, mu, absc, e):
    """(no crossing, exactly one crossing) on intervals [a, b] of h (rigorous bounds)."""
    finite = np.isfinite(b)
    s1, s2, s3, s4 = _bounds(a, b, mu, absc, absc.sum(axis=1)[:, None])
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


def pair_terms(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which poles of each row make the terms of a sum over μ = −λ²: (indices, valid, local).

    One term per real pole and per conjugate pair (the member with Im λ > 0, weight 2); modes
    with a feature inside x = ω² > 0 (Re μ > 0, i.e. ζ < 1/√2) first — ``local`` marks them
    in the first ``local.shape[1]`` columns —, then the other kept ones, then padding
    (``valid`` False).
    """
    keep = lam.imag >= 0.0
    peaky = (lam.imag > 0.0) & (lam.imag**2 > lam.real**2)
    order = np.argsort(np.where(peaky, 0, np.where(keep, 1, 2)), axis=1, kind="stable")
    sel = order[:, : int(keep.sum(axis=1).max())]
    local = np.take_along_axis(peaky, sel[:, : int(peaky.sum(axis=1).max())], axis=1)
    return sel, np.take_along_axis(keep, sel, axis=1), local


def phase_margins_from_t(
    lam: np.ndarray, r: np.ndarray, dd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Phase margins (deg, smallest |PM|; inf without a crossover) and the failed samples.

    ``T(jω) = dd + Σ_k r_k/(jω − λ_k)`` per sample (poles ``lam`` and residues ``r``, (K, n);
    feedthrough ``dd``, (K,)) is the closed-loop transfer from a disturbance at the loop break;
    the loop gain is L = −T/(1 + T). Every gain crossover (|L| = 1, i.e. Re T = −1/2) is
    bracketed with certified bounds and refined by Newton; samples whose brackets do not settle
    are flagged in the boolean ``failed`` array for the caller's exact fallback.
    """
    K = lam.shape[0]
    sel, valid, local = pair_terms(lam)
    m_loc = local.shape[1]
    lk = np.take_along_axis(lam, sel, axis=1)
    rk = np.take_along_axis(r, sel, axis=1)
    weight = np.where(lk.imag > 0.0, 2.0, 1.0)
    c = np.where(valid, -weight * lk * rk, 0.0)  # Re T(jω) = dd + Σ Re c_k/(ω² − μ_k)
    mu = np.where(valid, -(lk * lk), -1.0 + 0.0j)
    absc = np.abs(c)
    e = dd + 0.5

    # grid in x = ω² (as batch_metrics: coarse log points, far points, each mode's peak region)
    wn = np.where(valid, np.abs(lk), np.nan)
    w_lo, w_hi = 0.1 * np.nanmin(wn, axis=1), 3.0 * np.nanmax(wn, axis=1)
    coarse = w_lo[:, None] * (w_hi / w_lo)[:, None] ** np.linspace(0.0, 1.0, _XCOARSE)[None, :]
    far = np.concatenate(
        [w_lo[:, None] * np.array([1e-4, 1e-2, 0.3]), w_hi[:, None] * np.array([3.0, 30.0, 1e3])],
        axis=1,
    )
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
    for _ in range(_ROUNDS):
        if not s.size:
            break
        with np.errstate(invalid="ignore", over="ignore"):
            mid = np.where(
                np.isinf(b),
                100.0 * np.maximum(a, 1e-300),
                np.where((a > 0) & (b > 4 * a), np.sqrt(a * b), 0.5 * (a + b)),
            )
        mus, abss, es = mu[s], absc[s], e[s]
        hm, dm = (v[:, 0] for v in _h(mid[:, None], mus, c[s], es))
        s = np.concatenate([s, s])
        mus, abss, es = np.concatenate([mus, mus]), np.concatenate([abss, abss]), np.r_[es, es]
        a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
        ha, hb = np.concatenate([ha, hm]), np.concatenate([hm, hb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
        none, one = (
            v[:, 0]
            for v in _certify(
                a[:, None],
                b[:, None],
                ha[:, None],
                hb[:, None],
                da[:, None],
                db[:, None],
                mus,
                abss,
                es,
            )
        )
        found.append((s[one], a[one], b[one], ha[one], hb[one]))
        todo = ~(none | one)
        s, a, b, ha, hb, da, db = (v[todo] for v in (s, a, b, ha, hb, da, db))
    failed[np.unique(s)] = True

    pm = np.full(K, np.inf)
    fs, lo, hi, hlo, hhi = (np.concatenate(v) for v in zip(*found, strict=True))
    if fs.size:
        root = _newton(fs, lo, hi, hlo, hhi, mu, c, e)
        w = np.sqrt(root)
        t = dd[fs] + np.sum(r[fs] / (1j * w[:, None] - lam[fs]), axis=1)
        loop = -t / (1.0 + t)
        value = np.mod(np.degrees(np.angle(loop)), 360.0) - 180.0
        order = np.lexsort((np.abs(value), fs))
        first = np.r_[True, fs[order][1:] != fs[order][:-1]]
        pm[fs[order][first]] = value[order][first]
    return pm, failed


def _newton(s, lo, hi, hlo, hhi, mu, c, e, iterations: int = 60) -> np.ndarray:
    """The root of h in each certified bracket [lo, hi] (h monotone there): Newton steps from
    the secant point, bisection when a step leaves the bracket; relative step 1e-13 in x."""
    lo, hi = lo.copy(), hi.copy()
    mu, c, e = mu[s], c[s], e[s]
    x = lo - hlo * (hi - lo) / (hhi - hlo)
    x = np.where((x > lo) & (x < hi), x, 0.5 * (lo + hi))
    positive = hlo > 0
    for _ in range(iterations):
        hx, dx = (v[:, 0] for v in _h(x[:, None], mu, c, e))
        left = (hx > 0) == positive
        lo = np.where(left, x, lo)
        hi = np.where(left, hi, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - hx / dx
        new = np.where(np.isfinite(xn) & (xn >= lo) & (xn <= hi), xn, 0.5 * (lo + hi))
        new = np.where(hx == 0, x, new)
        converged = (np.abs(new - x) <= _NEWTON_RTOL * np.abs(new)) | (hi - lo <= _NEWTON_RTOL * hi)
        x = new
        if converged.all():
            break
    return x
