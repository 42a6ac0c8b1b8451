"""Compiled inner loops of the modal metrics: the same arithmetic as numpy, per grid point.

The certified bracketing of :mod:`.batch_metrics` and :mod:`.modal` evaluates sums over the
modes, ``F(x) = d² + Re Σ c_k/(x − μ_k)`` with two derivatives, the phase-margin function
``h(x)`` with one, and the bounds ``Σ |c_k|/dist(μ_k, [a, b])^(2j)``, on (samples × points)
arrays. numpy loops over the ~9 modes with whole-array temporaries and is memory-bound (after
``eig`` these loops were most of the sweep's time); here each point keeps its sums in registers.
The bisection rounds of both certified searches run in one call each (:func:`bisect_fm`,
:func:`bisect_h`: the rounds' midpoints, evaluations and certificates in C, the numpy rounds'
brackets in their order), with one interval per row certified in tiles across the rows.
Two fused kernels run whole pipelines per batch: :func:`pm_crossings` (the phase margin's grid,
certificates, bisection, Newton and T(jω)) and :func:`fm_grid` with :func:`fm_peaks` and
:func:`fm_cross_step` (the channel metrics' grid, certificates and refinements); the steps whose
numpy results C cannot reproduce bit for bit (numpy's SIMD ``log``, ``exp``, ``**``, complex
products and ``abs``) stay in numpy between them.

Each kernel performs exactly the numpy operations, in the same order, in IEEE double precision
(built with ``-ffp-contract=off``: no fused multiply-add; only + − × ÷ and √, all correctly
rounded), so the compiled and the numpy results are bit-identical — tests/analysis/test_kernels.py
checks that on random and on real closed-loop inputs. Without a C compiler (or with
``SWASHLAB_NO_COMPILE=1``) :data:`available` is False and the callers keep their numpy loops.
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

from swashlab.design.analysis.arrays import ComplexArray as _C
from swashlab.design.analysis.arrays import FloatArray as _F

__all__ = [
    "MAX_TERMS",
    "available",
    "bisect_fm",
    "bisect_h",
    "certify_fm",
    "certify_h",
    "enabled",
    "eval_points",
    "fm_cross_step",
    "fm_first_last",
    "fm_grid",
    "fm_peaks",
    "g_neg",
    "h_points",
    "interval_even_sums",
    "modal_available",
    "modal_inverse",
    "pair_terms",
    "pm_crossings",
    "reason",
    "residues",
    "smallest_abs",
]

_CODE = r"""
#include <math.h>
#include <stdlib.h>
typedef long long ll;

#define TILE 64


/* np.maximum: nan-propagating (branch-free, so that loops over points vectorise) */
static inline double vmax(double x, double y) { return (x >= y || x != x) ? x : y; }

/* The loop of the point evaluations: per row i (model r = rows[i]: modes mi, weights ci),
   its M points xi, then BODY (a macro: each kernel compiles to its own loop). */
#define EACH_ROW_OF_POINTS(...)                                                              \
  for (ll i = 0; i < K; ++i) {                                                               \
    const ll r = rows ? rows[i] : i;                                                         \
    const double* mi = mu + 2 * r * m;                                                       \
    const double* ci = c + 2 * r * m;                                                        \
    const double* restrict xi = x + i * M;                                                   \
    __VA_ARGS__                                                                              \
  }

/* the shared start of a mode's term at a point x: u = x − Re μ, 1/|x − μ|², α u */
#define POINT_TERM(x)                                                                        \
  const double u = (x) - mur;                                                                \
  const double u2 = u * u;                                                                   \
  const double inv = 1.0 / (u2 + q2);                                                        \
  const double au = al * u;

/* batch_metrics._eval_points: F, F', F'' at x (K, M); mu, c (K, m) complex interleaved.
   Loop order: per row, modes outside, points inside (each point's sums keep numpy's order). */
int sw_eval_points(ll K, ll M, ll m, const ll* rows, const double* x, const double* mu,
                   const double* c, const double* d2, double* restrict F, double* restrict F1,
                   double* restrict F2) {
  EACH_ROW_OF_POINTS(
    double* restrict f = F + i * M;
    double* restrict f1 = F1 + i * M;
    double* restrict f2 = F2 + i * M;
    for (ll j = 0; j < M; ++j) { f[j] = d2[r]; f1[j] = 0.0; f2[j] = 0.0; }
    for (ll k = 0; k < m; ++k) {
      const double mur = mi[2 * k], mui = mi[2 * k + 1];
      const double q2 = mui * mui;
      const double al = ci[2 * k];
      const double bq = ci[2 * k + 1] * mui;
      const double alq2 = al * q2;
      for (ll j = 0; j < M; ++j) {
        POINT_TERM(xi[j])
        f[j] += (au - bq) * inv;
        const double inv2 = inv * inv;
        f1[j] -= (u * (au - 2.0 * bq) - alq2) * inv2;
        f2[j] += ((2.0 * inv2) * inv) * (u2 * (au - 3.0 * bq) - q2 * (3.0 * au - bq));
      }
    }
  )
  return 0;
}

/* one mode's terms of the even sums over a tile: s0 += w/d², s1 += w/d⁴ (, s2 += w/d⁶);
   always inlined with a constant `six`, so that each call is its own loop without the test */
static inline __attribute__((always_inline)) void even_mode(
    ll n, const double* restrict av, const double* restrict bv, double p, double q2, double w,
    int six, double* restrict s0, double* restrict s1, double* restrict s2) {
  for (ll j = 0; j < n; ++j) {
    double dx = vmax(vmax(av[j] - p, p - bv[j]), 0.0);
    dx = dx * dx;
    dx = dx + q2;
    const double inv = 1.0 / dx;
    double t = w * inv;
    s0[j] += t;
    t *= inv;
    s1[j] += t;
    if (six) {
      t *= inv;
      s2[j] += t;
    }
  }
}

/* the even sums Σ|c_k|/d_k^2, ^4 (, ^6) of one row's intervals [a_j, b_j], j < n <= TILE */
static void even_tile(ll m, const double* mi, const double* ai, ll n, const double* restrict av,
                      const double* restrict bv, int nsum, double* restrict s0,
                      double* restrict s1, double* restrict s2) {
  for (ll j = 0; j < n; ++j) { s0[j] = 0.0; s1[j] = 0.0; s2[j] = 0.0; }
  for (ll k = 0; k < m; ++k) {
    const double p = mi[2 * k], q = mi[2 * k + 1], w = ai[k];
    if (nsum > 2)
      even_mode(n, av, bv, p, q * q, w, 1, s0, s1, s2);
    else
      even_mode(n, av, bv, p, q * q, w, 0, s0, s1, s2);
  }
}

/* modal.interval_sums: the even sums S_2, S_4 (, S_6) on intervals [a, b] (K, M) */
int sw_even_sums(ll K, ll M, ll m, const ll* rows, ll nsum, const double* a, const double* b,
                 const double* mu, const double* absc, double* out) {
  const ll KM = K * M;
  double s0[TILE], s1[TILE], s2[TILE];
  for (ll i = 0; i < K; ++i) {
    const ll r = rows ? rows[i] : i;
    for (ll j0 = 0; j0 < M; j0 += TILE) {
      const ll n = M - j0 < TILE ? M - j0 : TILE;
      const ll o = i * M + j0;
      even_tile(m, mu + 2 * r * m, absc + r * m, n, a + o, b + o, (int)nsum, s0, s1, s2);
      for (ll j = 0; j < n; ++j) {
        out[o + j] = s0[j];
        if (nsum > 1) out[KM + o + j] = s1[j];
        if (nsum > 2) out[2 * KM + o + j] = s2[j];
      }
    }
  }
  return 0;
}

/* numpy's pairwise summation of n contiguous doubles (np.add.reduce's order) */
static double np_sum(const double* a, ll n) {
  if (n < 8) {
    double res = 0.0;
    for (ll i = 0; i < n; ++i) res += a[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    ll i;
    for (i = 0; i < 8; ++i) r[i] = a[i];
    for (i = 8; i < n - (n % 8); i += 8)
      for (ll j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  ll n2 = n / 2;
  n2 -= n2 % 8;
  return np_sum(a, n2) + np_sum(a + n2, n - n2);
}

/* modal._h (the one-point branch, sums over the terms as numpy does): h, dh/dx at x (K,) */
int sw_h_single(ll K, ll m, const ll* rows, const double* x, const double* mu, const double* c,
                const double* e, double* h, double* dh) {
  double th[256], td[256];
  if (m > 256) return 1;
  for (ll i = 0; i < K; ++i) {
    const ll r = rows ? rows[i] : i;
    const double* mi = mu + 2 * r * m;
    const double* ci = c + 2 * r * m;
    for (ll k = 0; k < m; ++k) {
      const double mur = mi[2 * k], mui = mi[2 * k + 1];
      const double cr = ci[2 * k], cim = ci[2 * k + 1];
      const double u = x[i] - mur;
      const double inv = 1.0 / (u * u + mui * mui);
      th[k] = (cr * u - cim * mui) * inv;
      td[k] = (cr * (u * u - mui * mui) - ((2.0 * cim) * u) * mui) * (inv * inv);
    }
    h[i] = e[r] + np_sum(th, m);
    dh[i] = -np_sum(td, m);
  }
  return 0;
}

static inline double vmin(double x, double y) {
  if (x != x) return x;
  if (y != y) return y;
  return x <= y ? x : y;
}

/* modal.interval_sums for a tile of one row's intervals: S[p][j] = S_p, p = 1 … 2 nsum */
static void sums_tile(ll m, const double* mi, const double* ai, double sum_absc, ll n,
                      const double* av, const double* bv, int nsum, int exact_tail,
                      double S[7][TILE]) {
  even_tile(m, mi, ai, n, av, bv, nsum, S[2], S[4], S[6]);
  for (ll j = 0; j < n; ++j) {
    S[1][j] = sqrt(sum_absc * S[2][j]);
    S[3][j] = sqrt(S[2][j] * S[4][j]);
    if (nsum > 2) S[5][j] = sqrt(S[4][j] * S[6][j]);
  }
  if (!exact_tail) return;
  for (ll j = 0; j < n; ++j) {
    if (!isinf(bv[j])) continue;
    double tt[256];
    for (ll k = 0; k < m; ++k) {
      const double gap = vmax(av[j] - mi[2 * k], 0.0);
      const double q = mi[2 * k + 1];
      tt[k] = ai[k] / sqrt(gap * gap + q * q);
    }
    S[1][j] = np_sum(tt, m);
  }
}

/* sums_tile for a tile of single intervals [a_j, b_j], each of its own row rows[i0 + j]: the
   same operations per interval, with the intervals inside the loop over the modes (independent
   sums side by side instead of one dependent chain per interval) */
static void sums_gather(ll m, const ll* rows, ll i0, ll n, const double* mu, const double* absc,
                        const double* av, const double* bv, int nsum, int exact_tail,
                        double S[7][TILE]) {
  ll rr[TILE];
  for (ll j = 0; j < n; ++j) {
    rr[j] = rows ? rows[i0 + j] : i0 + j;
    S[2][j] = 0.0; S[4][j] = 0.0; S[6][j] = 0.0;
  }
  for (ll k = 0; k < m; ++k) {
    for (ll j = 0; j < n; ++j) {
      const double* mi = mu + 2 * rr[j] * m;
      const double p = mi[2 * k], q = mi[2 * k + 1], w = absc[rr[j] * m + k];
      const double q2 = q * q;
      double dx = vmax(vmax(av[j] - p, p - bv[j]), 0.0);
      dx = dx * dx;
      dx = dx + q2;
      const double inv = 1.0 / dx;
      double t = w * inv;
      S[2][j] += t;
      t *= inv;
      S[4][j] += t;
      if (nsum > 2) {
        t *= inv;
        S[6][j] += t;
      }
    }
  }
  for (ll j = 0; j < n; ++j) {
    const double* ai = absc + rr[j] * m;
    S[1][j] = sqrt(np_sum(ai, m) * S[2][j]);
    S[3][j] = sqrt(S[2][j] * S[4][j]);
    if (nsum > 2) S[5][j] = sqrt(S[4][j] * S[6][j]);
    if (exact_tail && isinf(bv[j])) {  /* a tail [a, ∞): S_1 exactly, as sums_tile */
      double T[7][TILE];
      sums_tile(m, mu + 2 * rr[j] * m, ai, 0.0, 1, av + j, bv + j, 2, 1, T);
      S[1][j] = T[1][0];
    }
  }
}

/* The loops of both certificates, per row i (model r = rows[i]) with ROW once per row:
   EACH_INTERVAL tiles each row's M intervals (the sums S of sums_tile(nsum, exact_tail)),
   EACH_SINGLE takes one interval per row (M = 1, the bisection rounds) and tiles across the
   rows (sums_gather); then BODY per interval o (end points av, bv; `finite`: bv < inf).
   Macros, so that each certificate compiles to its own loops, as if written out. */
#define EACH_INTERVAL(nsum, exact_tail, ROW, ...)                                            \
  for (ll i = 0; i < K; ++i) {                                                               \
    const ll r = rows ? rows[i] : i;                                                         \
    const double* mi = mu + 2 * r * m;                                                       \
    const double* ai = absc + r * m;                                                         \
    const double sum_absc = np_sum(ai, m);                                                   \
    ROW                                                                                      \
    double S[7][TILE];                                                                       \
    for (ll j0 = 0; j0 < M; j0 += TILE) {                                                    \
      const ll nt = M - j0 < TILE ? M - j0 : TILE;                                           \
      sums_tile(m, mi, ai, sum_absc, nt, a + i * M + j0, b + i * M + j0, nsum, exact_tail, S); \
      for (ll jj = 0; jj < nt; ++jj) {                                                       \
        const ll o = i * M + j0 + jj;                                                        \
        const double av = a[o], bv = b[o];                                                   \
        const int finite = isfinite(bv);                                                     \
        __VA_ARGS__                                                                          \
      }                                                                                      \
    }                                                                                        \
  }

#define EACH_SINGLE(nsum, exact_tail, ROW, ...)                                              \
  for (ll i0 = 0; i0 < K; i0 += TILE) {                                                      \
    const ll nt = K - i0 < TILE ? K - i0 : TILE;                                             \
    double S[7][TILE];                                                                       \
    sums_gather(m, rows, i0, nt, mu, absc, a + i0, b + i0, nsum, exact_tail, S);             \
    for (ll jj = 0; jj < nt; ++jj) {                                                         \
      const ll o = i0 + jj;                                                                  \
      const ll r = rows ? rows[o] : o;                                                       \
      ROW                                                                                    \
      const double av = a[o], bv = b[o];                                                     \
      const int finite = isfinite(bv);                                                       \
      __VA_ARGS__                                                                            \
    }                                                                                        \
  }

#define CERTIFY_FM_ARGS                                                                      \
  ll K, ll M, ll m, const ll *rows, const double *a, const double *b, const double *Fa,      \
      const double *F1a, const double *F2a, const double *Fb, const double *F1b,             \
      const double *F2b, const double *mu, const double *absc, const double *d2,             \
      const double *L2, const unsigned char *zero_dc, const double *xpm, double slack,       \
      double tiny_rel, unsigned char *cross_ok, unsigned char *peak_ok,                      \
      unsigned char *is_cross, unsigned char *has_max, double *upper, double *fmax_out

#define CERTIFY_FM_BODY                                                                      \
  const double h2 = finite ? 0.25 * ((bv - av) * (bv - av)) : 0.0;                           \
  const double slack0 = slack * (d2[r] + S[1][jj]);                                          \
  const double E0 = finite ? h2 * S[3][jj] + slack0 : INFINITY;                              \
  const double E1 = finite ? (3.0 * h2) * S[4][jj] + slack * S[2][jj] : INFINITY;            \
  const double E2 = finite ? (12.0 * h2) * S[5][jj] + slack * S[3][jj] : INFINITY;           \
  const double sA = Fa[o] - L2[r], sB = Fb[o] - L2[r];                                       \
  const int nocross = ((sA * sB > 0.0) && (vmin(fabs(sA), fabs(sB)) > E0)) ||                \
                      (fabs(L2[r] - d2[r]) > S[1][jj] + slack0);                             \
  const int mono = (F1a[o] * F1b[o] > 0.0) && (vmin(fabs(F1a[o]), fabs(F1b[o])) > E1);       \
  const int single = (F2a[o] * F2b[o] > 0.0) && (vmin(fabs(F2a[o]), fabs(F2b[o])) > E2);     \
  const double fm = vmax(Fa[o], Fb[o]);                                                      \
  const double up = vmin(fm + E0, d2[r] + S[1][jj] + slack0);                                \
  const int tiny = (fabs(Fb[o] - Fa[o]) + 2.0 * E0) <= tiny_rel * fabs(fm);                  \
  const int above = av >= xpm[r];                                                            \
  const int zd = zero_dc[r] != 0;                                                            \
  peak_ok[o] = mono || single || tiny || above;                                              \
  cross_ok[o] = nocross || mono || zd;                                                       \
  is_cross[o] = (sA * sB <= 0.0) && (sA != sB) && !zd;                                       \
  has_max[o] = (F1a[o] > 0.0) && (F1b[o] <= 0.0) && !above && !tiny;                         \
  upper[o] = up;                                                                             \
  fmax_out[o] = fm;

/* batch_metrics._certify, fused with its interval_sums(highest=6, exact_tail=True) */
int sw_certify_fm(CERTIFY_FM_ARGS) {
  if (m > 256) return 1;
  EACH_INTERVAL(3, 1, , CERTIFY_FM_BODY)
  return 0;
}

/* sw_certify_fm for one interval per row (M = 1) */
int sw_certify_fm1(CERTIFY_FM_ARGS) {
  (void)M;
  if (m > 256) return 1;
  EACH_SINGLE(3, 1, , CERTIFY_FM_BODY)
  return 0;
}

#define CERTIFY_H_ARGS                                                                       \
  ll K, ll M, ll m, const ll *rows, const double *a, const double *b, const double *ha,      \
      const double *hb, const double *da, const double *db, const double *mu,                \
      const double *absc, const double *e, double slack, unsigned char *none_out,            \
      unsigned char *one_out

#define CERTIFY_H_BODY                                                                       \
  const double hw = finite ? 0.5 * (bv - av) : 0.0;                                          \
  const double slack0 = slack * (ae + S[1][jj]);                                             \
  const double e0 = (hw * hw) * S[3][jj] + slack0;                                           \
  const double e1 = ((3.0 * hw) * hw) * S[4][jj] + slack * S[2][jj];                         \
  const double hA = ha[o], hB = hb[o], dA = da[o], dB = db[o];                               \
  const int same = (hA > 0) == (hB > 0);                                                     \
  const int none = same && (vmin(fabs(hA), fabs(hB)) > e0) && (hA != 0) && (hB != 0);        \
  const int one = (hA * hB < 0) && ((dA > 0) == (dB > 0)) && (vmin(fabs(dA), fabs(dB)) > e1); \
  const int tail = !finite && (ae > S[1][jj] + slack0) && ((hA > 0) == (e[r] > 0));          \
  none_out[o] = finite ? none : tail;                                                        \
  one_out[o] = finite ? one : 0;

/* modal._certify (the gain crossovers), fused with its interval_sums(highest=4) */
int sw_certify_h(CERTIFY_H_ARGS) {
  EACH_INTERVAL(2, 0, const double ae = fabs(e[r]);, CERTIFY_H_BODY)
  return 0;
}

/* sw_certify_h for one interval per row (M = 1) */
int sw_certify_h1(CERTIFY_H_ARGS) {
  (void)M;
  EACH_SINGLE(2, 0, const double ae = fabs(e[r]);, CERTIFY_H_BODY)
  return 0;
}

/* modal._h (the many-point branch): h and dh/dx at x (K, M) */
int sw_h_points(ll K, ll M, ll m, const ll* rows, const double* x, const double* mu,
                const double* c, const double* e, double* restrict h, double* restrict dh) {
  EACH_ROW_OF_POINTS(
    double* restrict hi = h + i * M;
    double* restrict di = dh + i * M;
    for (ll j = 0; j < M; ++j) { hi[j] = e[r]; di[j] = 0.0; }
    for (ll k = 0; k < m; ++k) {
      const double mur = mi[2 * k], q = mi[2 * k + 1];
      const double al = ci[2 * k], bq = ci[2 * k + 1] * q;
      const double alqq = (al * q) * q, bq2 = 2.0 * bq, q2 = q * q;
      for (ll j = 0; j < M; ++j) {
        POINT_TERM(xi[j])
        hi[j] += (au - bq) * inv;
        di[j] -= ((au * u - alqq) - bq2 * u) * (inv * inv);
      }
    }
  )
  return 0;
}

/* numpy's complex division (Smith's method, as CDOUBLE_divide) */
static inline void cdiv(double ar, double ai, double br, double bi, double* qr, double* qi) {
  const double bra = fabs(br), bia = fabs(bi);
  if (bra >= bia) {
    if (bra == 0 && bia == 0) { *qr = ar / bra; *qi = ai / bra; return; }
    const double rat = bi / br, scl = 1.0 / (br + bi * rat);
    *qr = (ar + ai * rat) * scl;
    *qi = (ai - ar * rat) * scl;
  } else {
    const double rat = br / bi, scl = 1.0 / (bi + br * rat);
    *qr = (ar * rat + ai) * scl;
    *qi = (ai * rat - ar) * scl;
  }
}

/* numpy's pairwise sum of n complex numbers (interleaved), as CDOUBLE_pairwise_sum */
static void np_csum(const double* a, ll n2, double* rr, double* ri) {
  /* n2: number of doubles (2 × complex count) */
  if (n2 < 8) {
    double sr = -0.0, si = -0.0;
    for (ll i = 0; i < n2; i += 2) { sr += a[i]; si += a[i + 1]; }
    *rr = sr; *ri = si;
    return;
  }
  if (n2 <= 128) {
    double r[8];
    ll i;
    for (i = 0; i < 8; ++i) r[i] = a[i];
    for (i = 8; i < n2 - (n2 % 8); i += 8)
      for (ll j = 0; j < 8; ++j) r[j] += a[i + j];
    double sr = (r[0] + r[2]) + (r[4] + r[6]);
    double si = (r[1] + r[3]) + (r[5] + r[7]);
    for (; i < n2; i += 2) { sr += a[i]; si += a[i + 1]; }
    *rr = sr; *ri = si;
    return;
  }
  ll h = n2 / 2;
  h -= h % 8;
  double r1, i1, r2, i2;
  np_csum(a, h, &r1, &i1);
  np_csum(a + h, n2 - h, &r2, &i2);
  *rr = r1 + r2; *ri = i1 + i2;
}

/* ModalStack's V⁻¹ of a real matrix's eigenvectors V (numpy.linalg.eig's complex form) through
   the real form R = [.. Re v_k, Im v_k ..] (one column per real mode, two per conjugate pair):
   R = V T with T block-diagonal, so V⁻¹ = T R⁻¹: rows k, k+1 of V⁻¹ are (X_k ∓ j X_(k+1))/2 of
   X = R⁻¹ (real LU with partial pivoting: a quarter of the complex inverse's work). Also the
   Frobenius norms of V and V⁻¹. status: 0 done, 1 singular (exact zero pivot), 2 not of the
   conjugate-pair form (the caller inverts that row in numpy). */
int sw_modal_inverse(ll N, ll n, const double* lam, const double* v, double* vinv, double* fro,
                     unsigned char* status) {
  if (n > 64) return 1;
  double R[64 * 64], X[64 * 128];
  for (ll s = 0; s < N; ++s) {
    const double* L = lam + 2 * s * n;
    const double* V = v + 2 * s * n * n;
    double* W = vinv + 2 * s * n * n;
    int form = 1;
    for (ll k = 0; k < n && form; ++k) {
      const double li = L[2 * k + 1];
      if (li == 0.0) {
        for (ll i = 0; i < n; ++i) {
          R[i * n + k] = V[2 * (i * n + k)];
          if (V[2 * (i * n + k) + 1] != 0.0) form = 0;
        }
      } else if (li > 0.0 && k + 1 < n && L[2 * k + 2] == L[2 * k] && L[2 * k + 3] == -li) {
        for (ll i = 0; i < n; ++i) {
          const double re = V[2 * (i * n + k)], im = V[2 * (i * n + k) + 1];
          if (V[2 * (i * n + k + 1)] != re || V[2 * (i * n + k + 1) + 1] != -im) form = 0;
          R[i * n + k] = re;
          R[i * n + k + 1] = im;
        }
        ++k;
      } else {
        form = 0;
      }
    }
    if (!form) { status[s] = 2; continue; }
    /* Gauss-Jordan with partial pivoting on [R | I] (rows of width 2n): X = R⁻¹ */
    const ll w2 = 2 * n;
    for (ll i = 0; i < n; ++i) {
      double* g = X + i * w2;
      for (ll j = 0; j < n; ++j) { g[j] = R[i * n + j]; g[n + j] = 0.0; }
      g[n + i] = 1.0;
    }
    int singular = 0;
    for (ll k = 0; k < n; ++k) {
      ll p = k;
      double best = fabs(X[k * w2 + k]);
      for (ll i = k + 1; i < n; ++i) {
        const double t = fabs(X[i * w2 + k]);
        if (t > best) { best = t; p = i; }
      }
      if (best == 0.0 || best != best) { singular = 1; break; }
      /* columns <= k of the left half are never read again: the row operations skip them */
      double* restrict gk = X + k * w2;
      if (p != k) {
        double* restrict gp = X + p * w2;
        for (ll j = k; j < w2; ++j) { const double t = gk[j]; gk[j] = gp[j]; gp[j] = t; }
      }
      const double inv = 1.0 / gk[k];
      for (ll j = k + 1; j < w2; ++j) gk[j] *= inv;
      for (ll i = 0; i < n; ++i) {
        if (i == k) continue;
        double* restrict gi = X + i * w2;
        const double f = gi[k];
        if (f != 0.0)
          for (ll j = k + 1; j < w2; ++j) gi[j] -= f * gk[j];
      }
    }
    if (singular) {
      status[s] = 1;
      for (ll i = 0; i < 2 * n * n; ++i) W[i] = 0.0;
      fro[2 * s] = INFINITY; fro[2 * s + 1] = INFINITY;
      continue;
    }
    double fv[4] = {0.0, 0.0, 0.0, 0.0}, fw[4] = {0.0, 0.0, 0.0, 0.0};
    ll i4 = 0;
    for (; i4 + 4 <= 2 * n * n; i4 += 4)
      for (ll t = 0; t < 4; ++t) fv[t] += V[i4 + t] * V[i4 + t];
    for (; i4 < 2 * n * n; ++i4) fv[0] += V[i4] * V[i4];
    for (ll k = 0; k < n; ++k) {
      const double* xk = X + k * w2 + n;
      if (L[2 * k + 1] == 0.0) {
        for (ll j = 0; j < n; ++j) { W[2 * (k * n + j)] = xk[j]; W[2 * (k * n + j) + 1] = 0.0; }
      } else {
        const double* xk1 = xk + w2;
        for (ll j = 0; j < n; ++j) {
          const double xr = 0.5 * xk[j], xi = 0.5 * xk1[j];
          W[2 * (k * n + j)] = xr; W[2 * (k * n + j) + 1] = -xi;
          W[2 * ((k + 1) * n + j)] = xr; W[2 * ((k + 1) * n + j) + 1] = xi;
        }
        ++k;
      }
    }
    for (i4 = 0; i4 + 4 <= 2 * n * n; i4 += 4)
      for (ll t = 0; t < 4; ++t) fw[t] += W[i4 + t] * W[i4 + t];
    for (; i4 < 2 * n * n; ++i4) fw[0] += W[i4] * W[i4];
    fro[2 * s] = sqrt((fv[0] + fv[1]) + (fv[2] + fv[3]));
    fro[2 * s + 1] = sqrt((fw[0] + fw[1]) + (fw[2] + fw[3]));
    status[s] = 0;
  }
  return 0;
}

/* modal.residues for m outputs: r[s, o, k] = (c[s, o] · v[s, :, k]) (w_k[s] · b[s]) */
int sw_residues(ll N, ll n, ll m, const double* v, const double* vinv, const double* b,
                const double* c, double* out) {
  if (n > 256) return 1;
  double wb[512], cv[512];
  for (ll s = 0; s < N; ++s) {
    const double* V = v + 2 * s * n * n;
    const double* W = vinv + 2 * s * n * n;
    const double* B = b + s * n;
    for (ll k = 0; k < n; ++k) {
      double re = 0.0, im = 0.0;
      for (ll j = 0; j < n; ++j) {
        re += W[2 * (k * n + j)] * B[j];
        im += W[2 * (k * n + j) + 1] * B[j];
      }
      wb[2 * k] = re; wb[2 * k + 1] = im;
    }
    for (ll o = 0; o < m; ++o) {
      const double* Cr = c + (s * m + o) * n;
      for (ll k = 0; k < n; ++k) { cv[2 * k] = 0.0; cv[2 * k + 1] = 0.0; }
      for (ll i = 0; i < n; ++i) {
        const double ci = Cr[i];
        if (ci == 0.0) continue;
        const double* Vi = V + 2 * i * n;
        for (ll k = 0; k < 2 * n; ++k) cv[k] += ci * Vi[k];
      }
      double* O = out + 2 * (s * m + o) * n;
      for (ll k = 0; k < n; ++k) {
        const double ar = cv[2 * k], ai = cv[2 * k + 1], br = wb[2 * k], bi = wb[2 * k + 1];
        O[2 * k] = ar * br - ai * bi;
        O[2 * k + 1] = ar * bi + ai * br;
      }
    }
  }
  return 0;
}

/* certified_fast_path's G(−λ_k) = D + Σ_l r_l/(−λ_k − λ_l): lk (K, m), lam, r (K, n) */
int sw_g_neg(ll K, ll m, ll n, const double* lk, const double* lam, const double* r,
             const double* D, double* out) {
  double t[512];
  if (n > 256) return 1;
  for (ll i = 0; i < K; ++i) {
    const double* li = lam + 2 * i * n;
    const double* ri = r + 2 * i * n;
    for (ll k = 0; k < m; ++k) {
      const double nr = -lk[2 * (i * m + k)], ni = -lk[2 * (i * m + k) + 1];
      for (ll l = 0; l < n; ++l)
        cdiv(ri[2 * l], ri[2 * l + 1], nr - li[2 * l], ni - li[2 * l + 1], &t[2 * l],
             &t[2 * l + 1]);
      double sr, si;
      np_csum(t, 2 * n, &sr, &si);
      out[2 * (i * m + k)] = D[i] + sr;
      out[2 * (i * m + k) + 1] = 0.0 + si;
    }
  }
  return 0;
}
/* --- the bisection rounds of the certified brackets, all in one call ---------------------- */

/* the intervals of a bisection, struct of arrays: row s, ends a < b, values at both ends */
typedef struct { ll* s; double* v[8]; } ivals;

static int ivals_alloc(ivals* iv, ll n, int nv) {
  iv->s = (ll*)malloc(sizeof(ll) * (n > 0 ? n : 1));
  int ok = iv->s != 0;
  for (int f = 0; f < 8; ++f) {
    iv->v[f] = f < nv ? (double*)malloc(sizeof(double) * (n > 0 ? n : 1)) : 0;
    ok = ok && (f >= nv || iv->v[f] != 0);
  }
  return ok;
}

static void ivals_free(ivals* iv) {
  free(iv->s);
  for (int f = 0; f < 8; ++f) free(iv->v[f]);
}

/* a copy of n intervals (rows s0, nv value columns v0) */
static int ivals_copy(ivals* iv, ll n, int nv, const ll* s0, const double* const* v0) {
  if (!ivals_alloc(iv, n, nv)) { ivals_free(iv); return 0; }
  for (ll i = 0; i < n; ++i) {
    iv->s[i] = s0[i];
    for (int f = 0; f < nv; ++f) iv->v[f][i] = v0[f][i];
  }
  return 1;
}

/* interval `from` moved to position `to` (to <= from: compaction in place) */
static inline void ivals_move(ivals* iv, ll to, ll from, int nv) {
  iv->s[to] = iv->s[from];
  for (int f = 0; f < nv; ++f) iv->v[f][to] = iv->v[f][from];
}

/* the next round's intervals: the `keep` undecided halves of `kid` (the round's scratch goes) */
static ll ivals_advance(ivals* cur, ivals* kid, ll keep, void* scratch) {
  free(scratch);
  ivals_free(cur);
  *cur = *kid;
  return keep;
}

/* the end of a bisection: rows with intervals left fail; the buffers go */
static void ivals_finish(ivals* iv, ll n, int status, unsigned char* failed) {
  if (!status)
    for (ll i = 0; i < n; ++i) failed[iv->s[i]] = 1;
  ivals_free(iv);
}

/* append interval i of `from` (nv values, then `extra` when out_extra) to the outputs */
static int ivals_emit(const ivals* from, ll i, int nv, ll* count, ll cap, ll* s_out,
                      double** v_out) {
  if (*count >= cap) return 0;
  s_out[*count] = from->s[i];
  for (int f = 0; f < nv; ++f) v_out[f][*count] = from->v[f][i];
  ++*count;
  return 1;
}

/* modal.phase_margins_from_t's bisection rounds: the undecided intervals (s, a, b, h_a, h_b,
   h'_a, h'_b), n0 of them, are halved at the same points, with the same h (sw_h_single) and
   certificates (sw_certify_h) as the numpy rounds, until every half has no crossing or exactly
   one; the one-crossing halves come out (s, a, b, h_a, h_b) in the numpy rounds' order, and
   failed[s] marks rows with intervals left after `rounds`. Returns 0; 3 when more than `cap`
   brackets come out, 4 without memory (the caller then runs the numpy rounds). */
int sw_bisect_h(ll n0, ll m, ll rounds, const ll* s0, const double* const* v0, const double* mu,
                const double* c, const double* absc, const double* e, double slack, ll cap,
                ll* fs, double** fv, ll* found, unsigned char* failed) {
  enum { A, B, HA, HB, DA, DB };
  ivals cur, kid;
  if (m > 256) return 1;
  if (!ivals_copy(&cur, n0, 6, s0, v0)) return 4;
  ll n = n0, nf = 0;
  int status = 0;
  for (ll round = 0; round < rounds && n > 0 && !status; ++round) {
    if (!ivals_alloc(&kid, 2 * n, 6)) { ivals_free(&kid); status = 4; break; }
    double* mid = kid.v[B];  /* the left halves' right ends */
    for (ll i = 0; i < n; ++i) {
      const double a = cur.v[A][i], b = cur.v[B][i];
      mid[i] = isinf(b) ? 100.0 * vmax(a, 1e-300)
                        : ((a > 0 && b > 4.0 * a) ? sqrt(a * b) : 0.5 * (a + b));
    }
    double* hm = kid.v[HB];
    double* dm = kid.v[DB];
    sw_h_single(n, m, cur.s, mid, mu, c, e, hm, dm);
    for (ll i = 0; i < n; ++i) {
      const ll j = n + i;
      kid.s[i] = kid.s[j] = cur.s[i];
      kid.v[A][i] = cur.v[A][i]; kid.v[HA][i] = cur.v[HA][i]; kid.v[DA][i] = cur.v[DA][i];
      kid.v[A][j] = mid[i]; kid.v[HA][j] = hm[i]; kid.v[DA][j] = dm[i];
      kid.v[B][j] = cur.v[B][i]; kid.v[HB][j] = cur.v[HB][i]; kid.v[DB][j] = cur.v[DB][i];
    }
    unsigned char* flags = (unsigned char*)malloc(4 * n);
    if (!flags) { ivals_free(&kid); status = 4; break; }
    sw_certify_h1(2 * n, 1, m, kid.s, kid.v[A], kid.v[B], kid.v[HA], kid.v[HB], kid.v[DA],
                 kid.v[DB], mu, absc, e, slack, flags, flags + 2 * n);
    ll keep = 0;
    for (ll i = 0; i < 2 * n; ++i) {
      if (flags[2 * n + i]) {
        if (!ivals_emit(&kid, i, 4, &nf, cap, fs, fv)) { status = 3; break; }
      } else if (!flags[i]) {
        ivals_move(&kid, keep++, i, 6);
      }
    }
    n = ivals_advance(&cur, &kid, keep, flags);
  }
  ivals_finish(&cur, n, status, failed);
  *found = nf;
  return status;
}

/* --- modal.phase_margins_from_t after its terms, in one call ------------------------------ */

/* np.sort's order: NaN last */
static inline int sort_less(double a, double b) { return a < b || (b != b && a == a); }

/* append interval (s, v[0 … nv)) to iv (n of them, room for *room; grown as needed) */
static int ivals_push(ivals* iv, ll* n, ll* room, int nv, ll s, const double* v) {
  if (*n == *room) {
    const ll more = 2 * *room + 64;
    ll* ns = (ll*)realloc(iv->s, sizeof(ll) * more);
    if (!ns) return 0;
    iv->s = ns;
    for (int f = 0; f < nv; ++f) {
      double* nvf = (double*)realloc(iv->v[f], sizeof(double) * more);
      if (!nvf) return 0;
      iv->v[f] = nvf;
    }
    *room = more;
  }
  iv->s[*n] = s;
  for (int f = 0; f < nv; ++f) iv->v[f][*n] = v[f];
  ++*n;
  return 1;
}

/* the values x[0 … n) (nearly in order) and y[0 … ny) sorted as np.sort into x[0 … n + ny) */
static void sort_merged(double* x, ll n, double* y, ll ny) {
  for (int pass = 0; pass < 2; ++pass) {  /* insertion sorts of x, then of y */
    double* z = pass ? y : x;
    for (ll q = 1; q < (pass ? ny : n); ++q) {
      const double v = z[q];
      ll k = q;
      for (; k > 0 && sort_less(v, z[k - 1]); --k) z[k] = z[k - 1];
      z[k] = v;
    }
  }
  for (ll i = n - 1, j = ny - 1, k = n + ny - 1; j >= 0; --k)  /* merged from the back */
    x[k] = (i >= 0 && sort_less(y[j], x[i])) ? x[i--] : y[j--];
}

/* modal._newton for one bracket [lo, hi] of row s (its iterations are independent per root) */
static double pm_newton(ll s, double lo, double hi, double hlo, double hhi, ll m,
                        const double* mu, const double* c, const double* e, double rtol,
                        ll iterations) {
  double x = lo - (hlo * (hi - lo)) / (hhi - hlo);
  x = ((x > lo) && (x < hi)) ? x : 0.5 * (lo + hi);
  for (ll it = 0; it < iterations; ++it) {
    double hx, dx;
    sw_h_single(1, m, &s, &x, mu, c, e, &hx, &dx);
    if ((hx > 0) == (hlo > 0)) lo = x; else hi = x;
    const double xn = x - hx / dx;
    double nw = (isfinite(xn) && (xn >= lo) && (xn <= hi)) ? xn : 0.5 * (lo + hi);
    if (hx == 0) nw = x;
    const int converged = (fabs(nw - x) <= rtol * fabs(nw)) || (hi - lo <= rtol * hi);
    x = nw;
    if (converged) break;
  }
  return x;
}

/* modal.pair_terms: per row the stable order of the poles by kind (0: Im λ > 0 and
   (Im λ)² > (Re λ)², 1: Im λ >= 0, 2: the rest), its first *width (the most kept poles of a
   row) in sel (K × width), counts (kept, kind 0) per row, and each of the ng complex arrays
   gather (K × n) taken at sel into out (K × width) */
int sw_pair_terms(ll K, ll n, const double* lam, ll ng, const double* const* gather, ll* sel,
                  ll* counts, double* const* out, ll* width) {
  ll w = 0;
  for (ll i = 0; i < K; ++i) {
    const double* li = lam + 2 * i * n;
    ll keep = 0, peaky = 0;
    for (ll k = 0; k < n; ++k) {
      const double re = li[2 * k], im = li[2 * k + 1];
      keep += im >= 0.0;
      peaky += (im > 0.0) && (im * im > re * re);
    }
    counts[2 * i] = keep;
    counts[2 * i + 1] = peaky;
    w = keep > w ? keep : w;
  }
  for (ll i = 0; i < K; ++i) {
    const double* li = lam + 2 * i * n;
    ll* si = sel + i * w;
    ll j = 0;
    for (int kind = 0; kind < 3 && j < w; ++kind)
      for (ll k = 0; k < n && j < w; ++k) {
        const double re = li[2 * k], im = li[2 * k + 1];
        const int kk = (im > 0.0) && (im * im > re * re) ? 0 : (im >= 0.0 ? 1 : 2);
        if (kk == kind) si[j++] = k;
      }
    for (ll g = 0; g < ng; ++g)
      for (ll q = 0; q < w; ++q) {
        out[g][2 * (i * w + q)] = gather[g][2 * (i * n + si[q])];
        out[g][2 * (i * w + q) + 1] = gather[g][2 * (i * n + si[q]) + 1];
      }
  }
  *width = w;
  return 0;
}

/* per row s < K the value v[q] (fs[q] = s) of smallest |v| as np.lexsort((|v|, fs))'s first
   of the row (the first of equal ones; nan last); inf for rows without any */
int sw_smallest_abs(ll K, ll n, const ll* fs, const double* v, ll* best, double* out) {
  for (ll s = 0; s < K; ++s) best[s] = -1;
  for (ll q = 0; q < n; ++q) {
    const ll s = fs[q];
    if (best[s] < 0 || sort_less(fabs(v[q]), fabs(v[best[s]]))) best[s] = q;
  }
  for (ll s = 0; s < K; ++s) out[s] = best[s] < 0 ? INFINITY : v[best[s]];
  return 0;
}

/* modal.phase_margins_from_t from its terms (mu, c, absc, e: K × m; the first m_loc terms
   local where `local`) to T(jω) at each refined crossover: per row the grid in x = ω² (0, the
   squares of w_lo·far[0:3], w_hi·far[3:6] and the coarse points, each local mode's
   Re μ + xl·|Im μ| where > 0, else 0; sorted as np.sort), h there (sw_h_points), the
   certificates (sw_certify_h); the one-crossing intervals in row order, then those of the
   bisection of the undecided ones (sw_bisect_h), each refined by _newton, and T(jω) there
   (sw_g_neg on the row's n poles lam, residues r, feedthrough dd). Out: the rows fs and T of
   the *n_out crossovers, failed as sw_bisect_h. Returns 0; 3 when more than `cap` crossovers
   come out, 4 without memory. */
int sw_pm_crossings(ll K, ll m, ll m_loc, ll n_coarse, ll n_xl, ll n, const double* const* terms,
                    const unsigned char* local, const double* const* grid,
                    const double* const* loop, double slack, ll rounds, double rtol,
                    ll iterations, ll cap, ll* fs, double* t, ll* n_out, unsigned char* failed) {
  const double *mu = terms[0], *c = terms[1], *absc = terms[2], *e = terms[3];
  const double *coarse = grid[0], *w_lo = grid[1], *w_hi = grid[2], *far = grid[3];
  const double *xl = grid[4], *lam = loop[0], *r = loop[1], *dd = loop[2];
  if (m > 256 || n > 256) return 1;
  const ll M = 7 + n_coarse + n_xl * m_loc;
  double* buf = (double*)malloc(sizeof(double) * (6 * M + 4 * (cap > 0 ? cap : 1)) + 2 * M);
  ivals todo;
  ll nt = 0, room = 64;
  const int ok = ivals_alloc(&todo, room, 6);
  if (!buf || !ok) { free(buf); ivals_free(&todo); return 4; }
  double *x = buf, *b = x + M, *h = b + M, *hb = h + M, *dh = hb + M, *db = dh + M;
  double *lo = db + M, *hi = lo + cap, *hlo = hi + cap, *hhi = hlo + cap;
  unsigned char* none = (unsigned char*)(hhi + cap);
  unsigned char* one = none + M;
  ll nf = 0;
  int status = 0;
  for (ll i = 0; i < K && !status; ++i) {
    const double* mi = mu + 2 * i * m;
    const unsigned char* li = local + i * m_loc;
    ll j = 0;
    x[j++] = 0.0;
    for (ll k = 0; k < m_loc; ++k)
      for (ll p = 0; p < n_xl; ++p)
        if (!(li[k] && mi[2 * k] + xl[p] * fabs(mi[2 * k + 1]) > 0.0)) x[j++] = 0.0;
    for (ll p = 0; p < 6 + n_coarse; ++p) {  /* in their order: w_lo·far, coarse, w_hi·far */
      const ll q = p - 3;
      const double f = p < 3          ? w_lo[i] * far[p]
                       : q < n_coarse ? coarse[i * n_coarse + q]
                                      : w_hi[i] * far[q - n_coarse + 3];
      x[j++] = f * f;
    }
    ll nl = 0;
    for (ll k = 0; k < m_loc; ++k)
      for (ll p = 0; p < n_xl; ++p) {
        const double v = mi[2 * k] + xl[p] * fabs(mi[2 * k + 1]);
        if (li[k] && v > 0.0) b[nl++] = v;
      }
    sort_merged(x, j, b, nl);
    sw_h_points(1, M, m, 0, x, mi, c + 2 * i * m, e + i, h, dh);
    for (ll q = 0; q + 1 < M; ++q) { b[q] = x[q + 1]; hb[q] = h[q + 1]; db[q] = dh[q + 1]; }
    b[M - 1] = INFINITY; hb[M - 1] = 0.0; db[M - 1] = 0.0;
    sw_certify_h(1, M, m, 0, x, b, h, hb, dh, db, mi, absc + i * m, e + i, slack, none, one);
    for (ll q = 0; q < M; ++q) {
      if (one[q]) {
        if (nf >= cap) { status = 3; break; }
        fs[nf] = i; lo[nf] = x[q]; hi[nf] = b[q]; hlo[nf] = h[q]; hhi[nf] = hb[q];
        ++nf;
      } else if (!none[q]) {
        const double v[6] = {x[q], b[q], h[q], hb[q], dh[q], db[q]};
        if (!ivals_push(&todo, &nt, &room, 6, i, v)) { status = 4; break; }
      }
    }
  }
  ll nb = 0;
  if (!status) {
    double* into[4] = {lo + nf, hi + nf, hlo + nf, hhi + nf};
    status = sw_bisect_h(nt, m, rounds, todo.s, (const double* const*)todo.v, mu, c, absc, e,
                         slack, cap - nf, fs + nf, into, &nb, failed);
  }
  ivals_free(&todo);
  if (!status) {
    nf += nb;
    for (ll q = 0; q < nf; ++q) {
      const ll s = fs[q];
      const double w = sqrt(pm_newton(s, lo[q], hi[q], hlo[q], hhi[q], m, mu, c, e, rtol,
                                      iterations));
      const double lk[2] = {-(0.0 * w - 1.0 * 0.0), -(0.0 * 0.0 + 1.0 * w)};  /* −(1j·w) */
      sw_g_neg(1, 1, n, lk, lam + 2 * s * n, r + 2 * s * n, dd + s, t + 2 * q);
    }
    *n_out = nf;
  }
  free(buf);
  return status;
}

/* batch_metrics._certify_all's bisection rounds: the intervals that failed the grid's
   certificates (s, a, b, F_a, F'_a, F''_a, F_b, F'_b, F''_b), n0 of them, are halved at
   _bisect_point with the same F (sw_eval_points) and certificates (sw_certify_fm) as the numpy
   rounds, with the same per-row bookkeeping: p_lo (the best certified maximum so far, updated
   in place) and failed (rows given up: a midpoint that does not split, or intervals left
   after `rounds`). Certified crossing brackets (cs, cv) and peak brackets (ps, pv, pup: their
   upper bound) come out in the numpy rounds' order. Returns 0; 3 when more than `cap`
   brackets of a kind come out, 4 without memory. */
int sw_bisect_fm(ll n0, ll m, ll rounds, const ll* s0, const double* const* v0,
                 const double* mu, const double* c, const double* absc, const double* d2,
                 const double* L2, const unsigned char* zero_dc, const double* xpm,
                 double slack, double tiny_rel, double* p_lo, unsigned char* failed, ll cap,
                 ll* cs, double** cv, ll* ncross, ll* ps, double** pv, double* pup,
                 ll* npeak) {
  enum { A, B, FA, F1A, F2A, FB, F1B, F2B };
  ivals cur, kid;
  if (m > 256) return 1;
  if (!ivals_copy(&cur, n0, 8, s0, v0)) return 4;
  ll n = n0, nc = 0, np_ = 0;
  int status = 0;
  for (ll round = 0; round < rounds && n > 0 && !status; ++round) {
    double* mid = (double*)malloc(sizeof(double) * n);
    if (!mid) { status = 4; break; }
    for (ll i = 0; i < n; ++i) {
      const double lo = cur.v[A][i], hi = cur.v[B][i];
      mid[i] = isinf(hi) ? 100.0 * lo : (lo > 0.0 ? sqrt(lo * hi) : hi / 16.0);
      if (!((mid[i] > lo) && (mid[i] < hi))) failed[cur.s[i]] = 1;
    }
    ll k = 0;
    for (ll i = 0; i < n; ++i) {
      if (failed[cur.s[i]]) continue;
      mid[k] = mid[i];
      ivals_move(&cur, k++, i, 8);
    }
    n = k;
    if (n == 0) { free(mid); break; }
    if (!ivals_alloc(&kid, 2 * n, 8)) { ivals_free(&kid); free(mid); status = 4; break; }
    double* Fm = kid.v[FB];
    double* F1m = kid.v[F1B];
    double* F2m = kid.v[F2B];
    sw_eval_points(n, 1, m, cur.s, mid, mu, c, d2, Fm, F1m, F2m);
    for (ll i = 0; i < n; ++i) {
      const ll j = n + i;
      kid.s[i] = kid.s[j] = cur.s[i];
      kid.v[A][i] = cur.v[A][i]; kid.v[B][i] = mid[i];
      kid.v[FA][i] = cur.v[FA][i]; kid.v[F1A][i] = cur.v[F1A][i]; kid.v[F2A][i] = cur.v[F2A][i];
      kid.v[A][j] = mid[i]; kid.v[B][j] = cur.v[B][i];
      kid.v[FA][j] = Fm[i]; kid.v[F1A][j] = F1m[i]; kid.v[F2A][j] = F2m[i];
      kid.v[FB][j] = cur.v[FB][i]; kid.v[F1B][j] = cur.v[F1B][i]; kid.v[F2B][j] = cur.v[F2B][i];
    }
    free(mid);
    const ll n2 = 2 * n;
    double* up = (double*)malloc(sizeof(double) * 2 * n2 + 4 * n2);
    if (!up) { ivals_free(&kid); status = 4; break; }
    double* fmax = up + n2;
    unsigned char* flags = (unsigned char*)(up + 2 * n2);
    unsigned char *cross_ok = flags, *peak_ok = flags + n2, *is_cross = flags + 2 * n2,
                  *has_max = flags + 3 * n2;
    sw_certify_fm1(n2, 1, m, kid.s, kid.v[A], kid.v[B], kid.v[FA], kid.v[F1A], kid.v[F2A],
                  kid.v[FB], kid.v[F1B], kid.v[F2B], mu, absc, d2, L2, zero_dc, xpm, slack,
                  tiny_rel, cross_ok, peak_ok, is_cross, has_max, up, fmax);
    for (ll i = 0; i < n2; ++i)
      if (has_max[i]) p_lo[kid.s[i]] = vmax(p_lo[kid.s[i]], fmax[i]);  /* np.maximum.at */
    ll keep = 0;
    for (ll i = 0; i < n2 && !status; ++i) {
      const int low = up[i] <= p_lo[kid.s[i]];
      const int ok = cross_ok[i] && (peak_ok[i] || low);
      if (ok && is_cross[i] && !ivals_emit(&kid, i, 8, &nc, cap, cs, cv)) status = 3;
      if (ok && has_max[i] && !low) {
        if (np_ < cap) pup[np_] = up[i];
        if (!ivals_emit(&kid, i, 8, &np_, cap, ps, pv)) status = 3;
      }
    }
    for (ll i = 0; i < n2; ++i) {  /* the undecided halves, compacted in place */
      const int low = up[i] <= p_lo[kid.s[i]];
      if (!(cross_ok[i] && (peak_ok[i] || low))) ivals_move(&kid, keep++, i, 8);
    }
    n = ivals_advance(&cur, &kid, keep, up);
  }
  ivals_finish(&cur, n, status, failed);
  *ncross = nc;
  *npeak = np_;
  return status;
}
"""

# --- batch_metrics.certified_fast_path fused: terms, grid, certificates, Newton refinements ---
_FM_CODE = r"""
/* append interval j of one row's columns v (8) to a list (row s_out, columns v_out) */
static inline int fm_emit(ll row, ll j, double* const* v, ll* count, ll cap, ll* s_out,
                          double** v_out) {
  if (*count >= cap) return 0;
  s_out[*count] = row;
  for (int f = 0; f < 8; ++f) v_out[f][*count] = v[f][j];
  ++*count;
  return 1;
}

/* x sorted ascending (finite values, zeros all +0: one result whatever the method): its first
   n0 values (about sorted) and then nrun runs of len (each about sorted) are insertion-sorted
   in turn, each run merged from the back into the sorted start (tmp: len scratch values) */
static void fm_sort_runs(double* x, double* tmp, ll n0, ll nrun, ll len) {
  ll n = 0;
  for (ll k = -1; k < nrun; ++k) {
    double* run = x + n;
    const ll nr = k < 0 ? n0 : len;
    for (ll j = 1; j < nr; ++j) {
      const double t = run[j];
      ll q = j;
      while (q > 0 && run[q - 1] > t) { run[q] = run[q - 1]; --q; }
      run[q] = t;
    }
    for (ll j = 0; j < nr; ++j) tmp[j] = run[j];
    ll i = n - 1, o = n + nr - 1;
    for (ll j = nr - 1; j >= 0; --o) x[o] = (i >= 0 && x[i] > tmp[j]) ? x[i--] : tmp[j--];
    n += nr;
  }
}

/* certified_fast_path's grid of row i in x = ω² (0, the far and coarse points squared, each
   local mode's points: 0 unless > 0), sorted; its F, F', F'' (F(0) = F0), the certificates of
   its intervals [x_j, x_(j+1)] and the tail (sw_certify_fm), p_lo (the best certified maximum)
   and the intervals in _certify_grid's order: crossing brackets (cs, cv), peak brackets (ps, pv,
   pup: upper bound) and the undecided ones (us, uv). Returns 0; 3 when more than `cap` of a
   kind come out, 4 without memory, 1 with more than 256 terms. */
int sw_fm_grid(ll K, ll m, ll m_loc, ll n_coarse, ll n_t, const double* mu, const double* c,
               const double* absc, const double* d2, const double* L2,
               const unsigned char* zero_dc, const double* xpm, const double* F0,
               const unsigned char* local, const double* w_lo, const double* w_hi,
               const double* coarse, const double* far, const double* loc_t, double slack,
               double tiny_rel, double* p_lo, ll cap, ll* cs, double** cv, ll* ncross, ll* ps,
               double** pv, double* pup, ll* npeak, ll* us, double** uv, ll* nund) {
  if (m > 256) return 1;
  const ll M = 7 + n_coarse + m_loc * n_t;
  double* buf = (double*)malloc(sizeof(double) * 10 * M + 4 * M);
  if (!buf) return 4;
  double* v[8];
  for (int f = 0; f < 8; ++f) v[f] = buf + f * M;
  double *x = v[0], *b = v[1], *F = v[2], *F1 = v[3], *F2 = v[4];
  double *upper = buf + 8 * M, *fmax = buf + 9 * M;
  unsigned char* flags = (unsigned char*)(buf + 10 * M);
  unsigned char *cross_ok = flags, *peak_ok = flags + M, *is_cross = flags + 2 * M,
                *has_max = flags + 3 * M;
  ll nc = 0, np_ = 0, nu = 0;
  int status = 0;
  for (ll i = 0; i < K && !status; ++i) {
    const double* mi = mu + 2 * i * m;
    ll n = 0;
    x[n++] = 0.0;
    for (int f = 0; f < 3; ++f) { const double t = w_lo[i] * far[f]; x[n++] = t * t; }
    for (ll j = 0; j < n_coarse; ++j) {
      const double t = coarse[i * n_coarse + j];
      x[n++] = t * t;
    }
    for (int f = 3; f < 6; ++f) { const double t = w_hi[i] * far[f]; x[n++] = t * t; }
    for (ll k = 0; k < m_loc; ++k) {
      const double mur = mi[2 * k], mui = mi[2 * k + 1];
      const int ok = local[i * m_loc + k] != 0;
      for (ll j = 0; j < n_t; ++j) {
        const double t = mur + loc_t[j] * mui;
        x[n++] = (ok && t > 0.0) ? t : 0.0;
      }
    }
    fm_sort_runs(x, fmax, 7 + n_coarse, m_loc, n_t);
    sw_eval_points(1, M, m, 0, x, mi, c + 2 * i * m, d2 + i, F, F1, F2);
    F[0] = F0[i];
    for (ll j = 0; j + 1 < M; ++j) {
      b[j] = x[j + 1]; v[5][j] = F[j + 1]; v[6][j] = F1[j + 1]; v[7][j] = F2[j + 1];
    }
    b[M - 1] = INFINITY; v[5][M - 1] = d2[i]; v[6][M - 1] = 0.0; v[7][M - 1] = 0.0;
    sw_certify_fm(1, M, m, 0, x, b, F, F1, F2, v[5], v[6], v[7], mi, absc + i * m, d2 + i,
                  L2 + i, zero_dc + i, xpm + i, slack, tiny_rel, cross_ok, peak_ok, is_cross,
                  has_max, upper, fmax);
    double lo = -INFINITY;
    for (ll j = 0; j < M; ++j) lo = vmax(lo, has_max[j] ? fmax[j] : -INFINITY);
    p_lo[i] = lo;
    for (ll j = 0; j < M && !status; ++j) {
      const int low = upper[j] <= lo;
      const int ok = cross_ok[j] && (peak_ok[j] || low);
      if (!ok) {
        if (!fm_emit(i, j, v, &nu, cap, us, uv)) status = 3;
        continue;
      }
      if (is_cross[j] && !fm_emit(i, j, v, &nc, cap, cs, cv)) status = 3;
      if (has_max[j] && !low) {
        if (np_ < cap) pup[np_] = upper[j];
        if (!fm_emit(i, j, v, &np_, cap, ps, pv)) status = 3;
      }
    }
  }
  free(buf);
  *ncross = nc;
  *npeak = np_;
  *nund = nu;
  return status;
}

static inline double fm_bisect_point(double lo, double hi) {
  return isinf(hi) ? 100.0 * lo : (lo > 0.0 ? sqrt(lo * hi) : hi / 16.0);
}

/* batch_metrics._refine_peaks and the largest peak per row: Newton on F' from the secant start
   in each peak bracket (s, a, b, F'_a, F'_b), n of them, as the numpy iterations (`iters`,
   relative step `rtol`); x, F at each bracket's maximum, and per row s the bracket of the
   largest F (the first of equals; nan only when all are): peak_x[s], peak_F[s]. */
int sw_fm_peaks(ll n, ll m, ll iters, double rtol, const ll* s, const double* a,
                const double* b, const double* f1a, const double* f1b, const double* mu,
                const double* c, const double* d2, double* xp, double* Fp, double* peak_x,
                double* peak_F, ll* best) {
  for (ll i = 0; i < n; ++i) {
    double lo = a[i], hi = b[i];
    const double f1lo = f1a[i], f1hi = f1b[i];
    double x = lo - (f1lo * (hi - lo)) / (f1hi - f1lo);
    x = (isfinite(x) && x > lo && x < hi) ? x : fm_bisect_point(lo, hi);
    if (f1hi == 0.0) x = hi;
    for (ll it = 0; it < iters && f1hi != 0.0; ++it) {
      double F, G1, G2;
      sw_eval_points(1, 1, m, s + i, &x, mu, c, d2, &F, &G1, &G2);
      if (G1 > 0.0) lo = x; else hi = x;
      const double xn = x - G1 / G2;
      const int inside = isfinite(xn) && (xn > lo) && (xn < hi);
      const int conv = (fabs(xn - x) <= rtol * x) || (G1 == 0.0);
      x = inside ? xn : (conv ? x : fm_bisect_point(lo, hi));
      if (conv || (hi - lo) <= rtol * hi) break;
    }
    double G1, G2;
    xp[i] = x;
    sw_eval_points(1, 1, m, s + i, &x, mu, c, d2, Fp + i, &G1, &G2);
  }
  for (ll i = 0; i < n; ++i) {
    const ll r = s[i];
    const ll j = best[r];
    if (j < 0 || (Fp[j] != Fp[j] && Fp[i] == Fp[i]) || Fp[i] > Fp[j]) best[r] = i;
  }
  for (ll i = 0; i < n; ++i) {
    const ll r = s[i];
    if (best[r] == i) { peak_x[r] = xp[i]; peak_F[r] = Fp[i]; }
  }
  return 0;
}

/* batch_metrics._first_last and the brackets to refine: over the crossing brackets (s, a, b),
   n of them, per row r (K) the first of the lowest a and the first of the highest b; first,
   last (the rows with a bracket, ascending; their count in *nrows) and idx (the brackets
   either names, ascending; their count in *nidx); best (2K) and mark (n) are scratch. */
int sw_fm_first_last(ll n, ll K, const ll* s, const double* a, const double* b, ll* first,
                     ll* last, ll* nrows, ll* idx, ll* nidx, ll* best, unsigned char* mark) {
  ll* lo = best;
  ll* hi = best + K;
  for (ll r = 0; r < K; ++r) { lo[r] = -1; hi[r] = -1; }
  for (ll i = 0; i < n; ++i) {
    const ll r = s[i];
    if (lo[r] < 0 || a[i] < a[lo[r]]) lo[r] = i;
    if (hi[r] < 0 || b[i] > b[hi[r]]) hi[r] = i;
    mark[i] = 0;
  }
  ll k = 0;
  for (ll r = 0; r < K; ++r) {
    if (lo[r] < 0) continue;
    first[k] = lo[r]; last[k] = hi[r]; ++k;
    mark[lo[r]] = 1; mark[hi[r]] = 1;
  }
  *nrows = k;
  k = 0;
  for (ll i = 0; i < n; ++i)
    if (mark[i]) idx[k++] = i;
  *nidx = k;
  return 0;
}

static inline double fm_sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : v * 0.0); }

/* one Newton iteration of batch_metrics._refine_crossings on the active brackets idx (n) of
   (s: model rows; x, lo, hi, flo: F − L2 at lo; l2), in two halves around numpy's log/exp
   step: phase 0 evaluates F, F' at x (xi, F, F1 out) and narrows the brackets; phase 1 takes
   the Newton points xn, moves x and compacts idx to the rows still active (*count of them). */
int sw_fm_cross_step(int phase, ll n, ll m, double rtol, ll* idx, const ll* s, double* x,
                    double* lo, double* hi, double* flo, const double* l2, const double* mu,
                    const double* c, const double* d2, double* xi, double* F, double* F1,
                    const double* xn, ll* count) {
  ll keep = 0;
  for (ll i = 0; i < n; ++i) {
    const ll j = idx[i];
    if (phase == 0) {
      double G2;
      xi[i] = x[j];
      sw_eval_points(1, 1, m, s + j, xi + i, mu, c, d2, F + i, F1 + i, &G2);
      const double g = F[i] - l2[j];
      if (fm_sign(g) == fm_sign(flo[j])) { lo[j] = xi[i]; flo[j] = g; } else hi[j] = xi[i];
      continue;
    }
    const double g = F[i] - l2[j];
    const int inside = isfinite(xn[i]) && (F[i] > 0.0) && (xn[i] > lo[j]) && (xn[i] < hi[j]);
    const int conv = (fabs(xn[i] - xi[i]) <= rtol * xi[i]) || (g == 0.0);
    x[j] = inside ? xn[i] : (conv ? xi[i] : fm_bisect_point(lo[j], hi[j]));
    if (!(conv || (hi[j] - lo[j]) <= rtol * hi[j])) idx[keep++] = j;
  }
  *count = phase == 0 ? n : keep;
  return 0;
}
"""
_P, _LL, _D = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double
_FM_SIGNATURES = (
    ("sw_fm_grid", [_LL, _LL, _LL, _LL, _LL, *[_P] * 14, _D, _D, _P, _LL, *[_P] * 10]),
    ("sw_fm_peaks", [_LL, _LL, _LL, _D, *[_P] * 13]),
    ("sw_fm_first_last", [_LL, _LL, *[_P] * 10]),
    ("sw_fm_cross_step", [ctypes.c_int, _LL, _LL, _D, *[_P] * 15]),
)

_FLAGS = ("-O3", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno")
MAX_TERMS = 256  # sw_h_single's buffer
_lock = threading.Lock()
_state: dict[str, object] = {}
_UNSET = object()


def _library(switch: str = "on") -> ctypes.CDLL | None:
    """The kernels' library, built and loaded once (None without a compiler or when ``switch``,
    "on" for the post-eig kernels or "modal" for :func:`modal_inverse`/:func:`residues`, is off)."""
    if not _state.get(switch, True):
        return None
    lib = _state.get("lib", _UNSET)
    if lib is not _UNSET:
        return lib  # type: ignore[return-value]
    with _lock:
        if "lib" not in _state:
            from swashlab.design.analysis.compiled import load_library

            lib, why = load_library(_CODE + _FM_CODE, "swashlab_kernels", _FLAGS)
            if lib is not None:
                p = ctypes.c_void_p
                ll = ctypes.c_longlong
                d = ctypes.c_double
                for name, args in (
                    ("sw_eval_points", [ll, ll, ll, p, p, p, p, p, p, p, p]),
                    ("sw_even_sums", [ll, ll, ll, p, ll, p, p, p, p, p]),
                    ("sw_h_points", [ll, ll, ll, p, p, p, p, p, p, p]),
                    ("sw_h_single", [ll, ll, p, p, p, p, p, p, p]),
                    ("sw_certify_fm", [ll, ll, ll, p, *[p] * 14, d, d, *[p] * 6]),
                    ("sw_certify_h", [ll, ll, ll, p, *[p] * 9, d, p, p]),
                    ("sw_certify_fm1", [ll, ll, ll, p, *[p] * 14, d, d, *[p] * 6]),
                    ("sw_certify_h1", [ll, ll, ll, p, *[p] * 9, d, p, p]),
                    ("sw_g_neg", [ll, ll, ll, p, p, p, p, p]),
                    ("sw_modal_inverse", [ll, ll, p, p, p, p, p]),
                    ("sw_residues", [ll, ll, ll, p, p, p, p, p]),
                    ("sw_bisect_h", [ll, ll, ll, p, p, p, p, p, p, d, ll, p, p, p, p]),
                    ("sw_pm_crossings", [*[ll] * 6, *[p] * 4, d, ll, d, ll, ll, *[p] * 4]),
                    ("sw_pair_terms", [ll, ll, p, ll, p, p, p, p, p]),
                    ("sw_smallest_abs", [ll, ll, p, p, p, p]),
                    ("sw_bisect_fm", [ll, ll, ll, p, p, *[p] * 7, d, d, p, p, ll, *[p] * 7]),
                    *_FM_SIGNATURES,
                ):
                    fn = getattr(lib, name)
                    fn.argtypes, fn.restype = args, ctypes.c_int
            _state["reason"] = why
            _state["lib"] = lib
    return _state["lib"]  # type: ignore[return-value]


def available() -> bool:
    """Whether the compiled kernels are in use (else the callers' numpy loops)."""
    return _library() is not None


def reason() -> str:
    """Why the kernels are not in use ("" when they are)."""
    if not _state.get("on", True) or not _state.get("modal", True):
        return "switched off (kernels.enabled(False))"
    _library()
    return str(_state["reason"])


def modal_available() -> bool:
    """Whether :func:`modal_inverse` and :func:`residues` are in use (else numpy's inverse)."""
    return _library("modal") is not None


@contextmanager
def enabled(on: bool, *, modal: bool | None = None) -> Iterator[None]:
    """Switch the kernels on or off inside a ``with`` block (the numpy paths when off).

    ``modal`` (default: as ``on``) switches :func:`modal_inverse` and :func:`residues` alone:
    unlike the post-eig kernels they are not bit-identical to their numpy path (a different,
    equally stable, order of operations: agreement to rounding, ~κ·1e-16 relative).
    For comparisons and tests; process-wide, so not for use while other threads evaluate.
    """
    before = _state.get("on", True), _state.get("modal", True)
    _state["on"] = bool(on)
    _state["modal"] = bool(on if modal is None else modal)
    try:
        yield
    finally:
        _state["on"], _state["modal"] = before


def _ptr(a: np.ndarray | None) -> int | None:
    return None if a is None else a.ctypes.data


def _real(a: np.ndarray) -> _F:
    return np.ascontiguousarray(a, dtype=np.float64)


def _cplx(a: np.ndarray) -> _C:
    return np.ascontiguousarray(a, dtype=np.complex128)


def _rows(rows: NDArray[np.intp] | None, n_models: int, K: int) -> NDArray[np.int64] | None:
    """Row indices into the per-model arrays (``None``: row i is model i)."""
    if rows is None:
        if n_models != K:
            raise ValueError(f"{K} rows for {n_models} models: pass rows")
        return None
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    if rows.shape != (K,) or (K and (rows.min() < 0 or rows.max() >= n_models)):
        raise ValueError("rows: one index per row, within the models")
    return rows


def eval_points(
    x: _F, mu: _C, c: _C, d2: _F, rows: NDArray[np.intp] | None = None
) -> tuple[_F, _F, _F]:
    """``batch_metrics._eval_points`` compiled: F, dF/dx, d²F/dx² at ``x`` (K, M).

    Row i of ``x`` uses model ``rows[i]`` of ``mu, c, d2`` (default: model i).
    """
    lib = _library()
    assert lib is not None
    x, mu, c, d2 = _real(x), _cplx(mu), _cplx(c), _real(d2)
    K, M = x.shape
    r = _rows(rows, mu.shape[0], K)
    F, F1, F2 = (np.empty((K, M)) for _ in range(3))
    lib.sw_eval_points(K, M, mu.shape[1], *map(_ptr, (r, x, mu, c, d2, F, F1, F2)))
    return F, F1, F2


def interval_even_sums(a: _F, b: _F, mu: _C, absc: _F, count: int) -> list[_F]:
    """The ``count`` (2 or 3) even sums ``Σ |c_k|/dist(μ_k, [a, b])^(2j)`` of ``interval_sums``."""
    lib = _library()
    assert lib is not None
    a, b = np.broadcast_arrays(_real(a), _real(b))
    a, b, mu, absc = _real(a), _real(b), _cplx(mu), _real(absc)
    K, M = a.shape
    out = np.empty((count, K, M))
    lib.sw_even_sums(
        K,
        M,
        mu.shape[1],
        _ptr(_rows(None, mu.shape[0], K)),
        count,
        *map(_ptr, (a, b, mu, absc, out)),
    )
    return list(out)


def h_points(x: _F, mu: _C, c: _C, e: _F, rows: NDArray[np.intp] | None = None) -> tuple[_F, _F]:
    """``modal._h`` compiled: h and dh/dx at ``x`` (K, M), each branch in its own order."""
    lib = _library()
    assert lib is not None
    x, mu, c, e = _real(x), _cplx(mu), _cplx(c), _real(e)
    K, M = x.shape
    r = _rows(rows, mu.shape[0], K)
    h, dh = np.empty((K, M)), np.empty((K, M))
    if M == 1:
        if mu.shape[1] > MAX_TERMS:
            raise ValueError(f"h_points: at most {MAX_TERMS} terms at one point per row")
        lib.sw_h_single(K, mu.shape[1], *map(_ptr, (r, x, mu, c, e, h, dh)))
    else:
        lib.sw_h_points(K, M, mu.shape[1], *map(_ptr, (r, x, mu, c, e, h, dh)))
    return h, dh


def certify_fm(
    ends: tuple[_F, ...],
    mu: _C,
    absc: _F,
    d2: _F,
    L2: _F,
    zero_dc: NDArray[np.bool_],
    x_peak_max: _F,
    slack: float,
    tiny_rel: float,
    rows: NDArray[np.intp] | None = None,
) -> tuple[NDArray, ...]:
    """``batch_metrics._certify`` compiled; row i of ``ends`` uses model ``rows[i]``."""
    lib = _library()
    assert lib is not None
    a = _real(ends[0])
    K, M = a.shape
    cols = [_real(np.broadcast_to(v, (K, M))) for v in ends]
    mu, absc = _cplx(mu), _real(absc)
    if mu.shape[1] > MAX_TERMS:
        raise ValueError(f"certify_fm: at most {MAX_TERMS} terms per row")
    r = _rows(rows, mu.shape[0], K)
    per_model = [_real(v) for v in (d2, L2)]
    zd = np.ascontiguousarray(zero_dc, dtype=np.uint8)
    flags = np.empty((4, K, M), dtype=np.uint8)
    upper, fmax = np.empty((K, M)), np.empty((K, M))
    (lib.sw_certify_fm1 if M == 1 else lib.sw_certify_fm)(
        K,
        M,
        mu.shape[1],
        *map(_ptr, (r, *cols, mu, absc, *per_model, zd, _real(x_peak_max))),
        slack,
        tiny_rel,
        *(_ptr(f) for f in flags),
        _ptr(upper),
        _ptr(fmax),
    )
    cross_ok, peak_ok, is_cross, has_max = flags.view(np.bool_)
    return cross_ok, peak_ok, is_cross, has_max, upper, fmax


def certify_h(
    a: _F,
    b: _F,
    ha: _F,
    hb: _F,
    da: _F,
    db: _F,
    mu: _C,
    absc: _F,
    e: _F,
    slack: float,
    rows: NDArray[np.intp] | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``modal._certify`` compiled: (no crossing, exactly one crossing) on intervals (K, M)."""
    lib = _library()
    assert lib is not None
    a = _real(a)
    K, M = a.shape
    cols = [_real(np.broadcast_to(v, (K, M))) for v in (a, b, ha, hb, da, db)]
    mu, absc = _cplx(mu), _real(absc)
    if mu.shape[1] > MAX_TERMS:
        raise ValueError(f"certify_h: at most {MAX_TERMS} terms per row")
    r = _rows(rows, mu.shape[0], K)
    flags = np.empty((2, K, M), dtype=np.uint8)
    (lib.sw_certify_h1 if M == 1 else lib.sw_certify_h)(
        K,
        M,
        mu.shape[1],
        *map(_ptr, (r, *cols, mu, absc, _real(e))),
        slack,
        _ptr(flags[0]),
        _ptr(flags[1]),
    )
    none, one = flags.view(np.bool_)
    return none, one


def g_neg(lam_k: _C, lam: _C, r: _C, D: _F) -> _C:
    """``D + Σ_l r_l/(−λ_k − λ_l)`` per row (K, m) of ``certified_fast_path``, numpy's order."""
    lib = _library()
    assert lib is not None
    lam_k, lam, r, D = _cplx(lam_k), _cplx(lam), _cplx(r), _real(D)
    K, m = lam_k.shape
    if lam.shape[1] > MAX_TERMS:
        raise ValueError(f"g_neg: at most {MAX_TERMS} poles per row")
    out = np.empty((K, m), dtype=np.complex128)
    lib.sw_g_neg(K, m, lam.shape[1], *map(_ptr, (lam_k, lam, r, D, out)))
    return out


def modal_inverse(
    lam: _C, v: _C
) -> tuple[_C, NDArray[np.uint8], NDArray[np.float64], NDArray[np.float64]]:
    """V⁻¹ of each eigenvector matrix ``v`` (N, n, n) of a real matrix with poles ``lam`` (N, n).

    Returns ``(v_inv, status, ‖V‖_F, ‖V⁻¹‖_F)``; ``status`` 0 done, 1 singular (norms inf,
    ``v_inv`` zero), 2 not numpy.linalg.eig's conjugate-pair form (left for numpy).
    """
    lib = _library("modal")
    assert lib is not None
    lam, v = _cplx(lam), _cplx(v)
    N, n = lam.shape
    if n > 64:
        raise ValueError("modal_inverse: at most 64 states")
    v_inv = np.empty_like(v)
    fro = np.empty((N, 2))
    status = np.empty(N, dtype=np.uint8)
    lib.sw_modal_inverse(N, n, *map(_ptr, (lam, v, v_inv, fro, status)))
    return v_inv, status, fro[:, 0], fro[:, 1]


def residues(v: _C, v_inv: _C, b: _F, c: _F) -> _C:
    """``modal.residues`` for m outputs: ``(c v_k)(w_k b)``, ``c`` (N, m, n) -> (N, m, n)."""
    lib = _library("modal")
    assert lib is not None
    v, v_inv, b, c = _cplx(v), _cplx(v_inv), _real(b), _real(c)
    N, m, n = c.shape
    if n > MAX_TERMS:
        raise ValueError(f"residues: at most {MAX_TERMS} states")
    out = np.empty((N, m, n), dtype=np.complex128)
    lib.sw_residues(N, n, m, *map(_ptr, (v, v_inv, b, c, out)))
    return out


def _pointers(columns: list[_F]) -> ctypes.Array:
    """A C array of the data pointers of ``columns``."""
    return (ctypes.c_void_p * len(columns))(*(c.ctypes.data for c in columns))


def _growing(attempt: Callable[[int], tuple[int, object]], cap: int) -> object:
    """``attempt(cap)``'s result, with ``cap`` growing 4× while the C call reports that its
    outputs were too small (status 3); None on any other failure (the numpy path then)."""
    while True:
        status, result = attempt(cap)
        if status != 3:
            return None if status else result
        cap *= 4


def bisect_h(
    s: NDArray[np.intp],
    ends: tuple[_F, ...],
    mu: _C,
    c: _C,
    absc: _F,
    e: _F,
    slack: float,
    rounds: int,
) -> tuple[tuple[NDArray, ...], NDArray[np.bool_]] | None:
    """``modal.phase_margins_from_t``'s bisection rounds compiled (the same brackets, in order).

    ``s`` (n,) the rows of the undecided intervals, ``ends`` their ``(a, b, h_a, h_b, h'_a,
    h'_b)``; returns the one-crossing brackets ``(s, a, b, h_a, h_b)`` and the rows with
    intervals left after ``rounds``, or None when the kernels are off (numpy rounds then).
    """
    lib = _library()
    if lib is None or mu.shape[1] > MAX_TERMS:
        return None
    mu, c, absc, e = _cplx(mu), _cplx(c), _real(absc), _real(e)
    s = np.ascontiguousarray(s, dtype=np.int64)
    cols = [_real(v) for v in ends]

    def attempt(cap: int) -> tuple[int, object]:
        fs, fv = np.empty(cap, dtype=np.int64), [np.empty(cap) for _ in range(4)]
        found = ctypes.c_longlong(0)
        failed = np.zeros(mu.shape[0], dtype=np.uint8)
        status = lib.sw_bisect_h(
            s.size, mu.shape[1], rounds, _ptr(s), _pointers(cols),
            *map(_ptr, (mu, c, absc, e)), slack, cap, _ptr(fs), _pointers(fv),
            ctypes.byref(found), _ptr(failed),
        )  # fmt: skip
        k = found.value
        return status, ((fs[:k], *(v[:k] for v in fv)), failed.view(np.bool_))

    return _growing(attempt, 4 * s.size + 64)  # type: ignore[return-value]


def pair_terms(
    lam: _C, *gather: _C
) -> tuple[NDArray[np.intp], NDArray[np.bool_], NDArray[np.bool_], list[_C]] | None:
    """``modal.pair_terms(lam)`` compiled, and each of ``gather`` (K, n) taken at its indices
    (as ``np.take_along_axis``); None when the kernels are off or there are no rows."""
    lib = _library()
    if lib is None or not lam.size:
        return None
    lam = _cplx(lam)
    K, n = lam.shape
    cols = [_cplx(g) for g in gather]
    sel, counts = np.empty(K * n, dtype=np.int64), np.empty((K, 2), dtype=np.int64)
    out = [np.empty(K * n, dtype=np.complex128) for _ in cols]
    width = ctypes.c_longlong(0)
    lib.sw_pair_terms(
        K, n, _ptr(lam), len(cols), _pointers(cols), _ptr(sel), _ptr(counts), _pointers(out),
        ctypes.byref(width),
    )  # fmt: skip
    w, w_loc = width.value, int(counts[:, 1].max())
    valid = np.arange(w) < counts[:, :1]
    local = np.arange(w_loc) < counts[:, 1:]
    return sel[: K * w].reshape(K, w), valid, local, [v[: K * w].reshape(K, w) for v in out]


def smallest_abs(K: int, rows: NDArray[np.intp], value: _F) -> _F | None:
    """Per row ``s < K`` the ``value[q]`` (``rows[q] = s``) of smallest ``|value|``, the first
    of equal ones and nan last (as ``np.lexsort``); inf for rows without; None when off."""
    lib = _library()
    if lib is None:
        return None
    rows, value = np.ascontiguousarray(rows, dtype=np.int64), _real(value)
    if rows.size and (rows.min() < 0 or rows.max() >= K):
        raise ValueError("smallest_abs: rows outside 0 … K − 1")
    out, best = np.empty(K), np.empty(K, dtype=np.int64)
    lib.sw_smallest_abs(K, rows.size, *map(_ptr, (rows, value, best, out)))
    return out


def pm_crossings(
    terms: tuple[_C, _C, _F, _F, NDArray[np.bool_]],
    grid: tuple[_F, _F, _F, _F, _F],
    loop: tuple[_C, _C, _F],
    slack: float,
    rounds: int,
    rtol: float,
    iterations: int,
) -> tuple[NDArray[np.intp], _C, NDArray[np.bool_]] | None:
    """``modal.phase_margins_from_t`` from its terms to T(jω) at the crossovers, in one call.

    ``terms`` ``(mu, c, absc, e, local)``, ``grid`` ``(coarse, w_lo, w_hi, far, xlocal)``,
    ``loop`` ``(lam, r, dd)``; returns the crossovers' rows and T there (the numpy path's
    brackets, in its order, refined as ``modal._newton``) and the failed rows, or None when
    the kernels are off or out of memory (the numpy path then).
    """
    lib = _library()
    mu, c, absc, e, local = terms
    lam, r, dd = loop
    if lib is None or mu.shape[1] > MAX_TERMS or lam.shape[1] > MAX_TERMS:
        return None
    model = [_cplx(mu), _cplx(c), _real(absc), _real(e)]
    local = np.ascontiguousarray(local, dtype=np.uint8)
    columns = [_real(v) for v in grid]
    per_row = [_cplx(lam), _cplx(r), _real(dd)]
    K, m = mu.shape
    sizes = (K, m, local.shape[1], columns[0].shape[1], columns[4].size, lam.shape[1])

    def attempt(cap: int) -> tuple[int, object]:
        fs, t = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.complex128)
        failed = np.zeros(K, dtype=np.uint8)
        found = ctypes.c_longlong(0)
        status = lib.sw_pm_crossings(
            *sizes, _pointers(model), _ptr(local), _pointers(columns), _pointers(per_row),
            slack, rounds, rtol, iterations, cap, _ptr(fs), _ptr(t), ctypes.byref(found),
            _ptr(failed),
        )  # fmt: skip
        k = found.value
        return status, (fs[:k], t[:k], failed.view(np.bool_))

    return _growing(attempt, 4 * K + 64)  # type: ignore[return-value]


def bisect_fm(
    s: NDArray[np.intp],
    ends: tuple[_F, ...],
    per_row: tuple[NDArray, ...],
    p_lo: _F,
    failed: NDArray[np.bool_],
    slack: float,
    tiny_rel: float,
    rounds: int,
) -> tuple[tuple[NDArray, ...], tuple[NDArray, ...], _F, _F, NDArray[np.bool_]] | None:
    """``batch_metrics._certify_all``'s bisection rounds compiled (the same brackets, in order).

    ``s`` (n,) the rows of the intervals the grid left, ``ends`` their ``(a, b, F_a, F'_a,
    F''_a, F_b, F'_b, F''_b)``, ``per_row`` ``(mu, c, absc, d2, L2, zero_dc, x_peak_max)``;
    ``p_lo``, ``failed`` per row as the rounds start. Returns the crossing brackets
    ``(s, *ends)``, the peak brackets, their upper bounds, and ``p_lo``, ``failed`` after the
    rounds; None when the kernels are off.
    """
    lib = _library()
    mu, c, absc, d2, L2, zero_dc, x_peak_max = per_row
    if lib is None or mu.shape[1] > MAX_TERMS:
        return None
    model = [_cplx(mu), _cplx(c), _real(absc), _real(d2), _real(L2)]
    model += [np.ascontiguousarray(zero_dc, dtype=np.uint8), _real(x_peak_max)]
    s = np.ascontiguousarray(s, dtype=np.int64)
    cols = [_real(v) for v in ends]

    def attempt(cap: int) -> tuple[int, object]:
        lo, fail = _real(p_lo).copy(), np.ascontiguousarray(failed, dtype=np.uint8).copy()
        cs, ps = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
        cv, pv = [np.empty(cap) for _ in range(8)], [np.empty(cap) for _ in range(8)]
        pup = np.empty(cap)
        nc, npk = ctypes.c_longlong(0), ctypes.c_longlong(0)
        status = lib.sw_bisect_fm(
            s.size, mu.shape[1], rounds, _ptr(s), _pointers(cols), *map(_ptr, model), slack,
            tiny_rel, _ptr(lo), _ptr(fail), cap, _ptr(cs), _pointers(cv), ctypes.byref(nc),
            _ptr(ps), _pointers(pv), _ptr(pup), ctypes.byref(npk),
        )  # fmt: skip
        k, q = nc.value, npk.value
        cross, peaks = (cs[:k], *(v[:k] for v in cv)), (ps[:q], *(v[:q] for v in pv))
        return status, (cross, peaks, pup[:q], lo, fail.view(np.bool_))

    return _growing(attempt, 4 * s.size + 64)  # type: ignore[return-value]


# --- certified_fast_path fused (batch_metrics) -------------------------------------------------


def fm_grid(
    model: tuple[NDArray, ...],
    grid: tuple[NDArray, ...],
    slack: float,
    tiny_rel: float,
) -> tuple[_F, tuple[NDArray, ...], tuple[NDArray, ...], _F, tuple[NDArray, ...]] | None:
    """``certified_fast_path``'s grid, its F and certificates up to the bisection, compiled.

    ``model`` is ``(mu, c, absc, d2, L2, zero_dc, x_peak_max, F0)`` per row, ``grid``
    ``(local, w_lo, w_hi, coarse, far, local_t)``: the local-mode flags (K, m_loc), the grid's
    ends, the coarse points (K, n), the far factors (6: 3 of ``w_lo``, 3 of ``w_hi``) and the
    offsets of the local points. Returns ``p_lo`` and the grid's crossing brackets ``(s,
    *ends)``, peak brackets, their upper bounds and undecided intervals, in ``_certify_grid``'s
    order; None when the kernels are off.
    """
    lib = _library()
    mu, c, absc, d2, L2, zero_dc, x_peak_max, F0 = model
    if lib is None or mu.shape[1] > MAX_TERMS:
        return None
    local, w_lo, w_hi, coarse, far, loc_t = grid
    K, m = mu.shape
    per_row = [_cplx(mu), _cplx(c), _real(absc), *map(_real, (d2, L2))]
    per_row += [np.ascontiguousarray(zero_dc, dtype=np.uint8), _real(x_peak_max), _real(F0)]
    per_row += [np.ascontiguousarray(local, dtype=np.uint8), *map(_real, (w_lo, w_hi, coarse))]
    per_row += [_real(far), _real(loc_t)]
    m_loc, n_coarse, n_t = local.shape[1], coarse.shape[1], loc_t.size

    def attempt(cap: int) -> tuple[int, object]:
        p_lo = np.empty(K)
        lists = [(np.empty(cap, dtype=np.int64), [np.empty(cap) for _ in range(8)]) for _ in "cpu"]
        pup = np.empty(cap)
        counts = [ctypes.c_longlong(0) for _ in "cpu"]
        (cs, cv), (ps, pv), (us, uv) = lists
        status = lib.sw_fm_grid(
            K, m, m_loc, n_coarse, n_t, *map(_ptr, per_row), slack, tiny_rel, _ptr(p_lo), cap,
            _ptr(cs), _pointers(cv), ctypes.byref(counts[0]), _ptr(ps), _pointers(pv),
            _ptr(pup), ctypes.byref(counts[1]), _ptr(us), _pointers(uv), ctypes.byref(counts[2]),
        )  # fmt: skip
        out = [
            (s[: n.value], *(v[: n.value] for v in v8))
            for (s, v8), n in zip(lists, counts, strict=True)
        ]
        return status, (p_lo, out[0], out[1], pup[: counts[1].value], out[2])

    return _growing(attempt, 4 * K + 64)  # type: ignore[return-value]


def fm_peaks(
    brackets: tuple[NDArray, ...], mu: _C, c: _C, d2: _F, iters: int, rtol: float
) -> tuple[_F, _F, _F, _F]:
    """``batch_metrics._refine_peaks`` compiled, with the largest peak of each row.

    ``brackets`` is ``(s, a, b, F'_a, F'_b)``; returns the maxima ``x``, ``F`` of the brackets
    and per row of ``mu, c, d2`` the ``x``, ``F`` of its largest (nan, −inf without a peak).
    """
    lib = _library()
    assert lib is not None
    s = np.ascontiguousarray(brackets[0], dtype=np.int64)
    a, b, f1a, f1b = (_real(v) for v in brackets[1:])
    mu, c, d2 = _cplx(mu), _cplx(c), _real(d2)
    K, n = mu.shape[0], s.size
    xp, Fp = np.empty(n), np.empty(n)
    peak_x, peak_F = np.full(K, np.nan), np.full(K, -np.inf)
    best = np.full(K, -1, dtype=np.int64)
    lib.sw_fm_peaks(
        n, mu.shape[1], iters, rtol,
        *map(_ptr, (s, a, b, f1a, f1b, mu, c, d2, xp, Fp, peak_x, peak_F, best)),
    )  # fmt: skip
    return xp, Fp, peak_x, peak_F


def fm_first_last(s: NDArray[np.intp], a: _F, b: _F, K: int) -> tuple[NDArray[np.int64], ...]:
    """``batch_metrics._first_last`` compiled, with the sorted union of both (the brackets to
    refine): of the crossing brackets ``(s, a, b)`` of ``K`` rows."""
    lib = _library()
    assert lib is not None
    s = np.ascontiguousarray(s, dtype=np.int64)
    a, b = _real(a), _real(b)
    n = s.size
    first, last, idx = (np.empty(n, dtype=np.int64) for _ in range(3))
    nrows, nidx = ctypes.c_longlong(0), ctypes.c_longlong(0)
    best, mark = np.empty(2 * K, dtype=np.int64), np.empty(n, dtype=np.uint8)
    lib.sw_fm_first_last(
        n, K, *map(_ptr, (s, a, b, first, last)), ctypes.byref(nrows), _ptr(idx),
        ctypes.byref(nidx), _ptr(best), _ptr(mark),
    )  # fmt: skip
    return first[: nrows.value], last[: nrows.value], idx[: nidx.value]


def fm_cross_step(
    phase: int,
    idx: NDArray[np.int64],
    brackets: tuple[NDArray, ...],
    model: tuple[NDArray, ...],
    steps: tuple[_F, _F, _F, _F],
    rtol: float,
) -> NDArray[np.int64]:
    """Half ``phase`` (0: evaluate and narrow; 1: move and compact) of one Newton iteration of
    ``batch_metrics._refine_crossings`` on the brackets ``idx``, in place.

    ``brackets`` is ``(s, x, lo, hi, flo, l2)``, ``model`` ``(mu, c, d2)`` (C-contiguous),
    ``steps`` ``(xi, F, F', xn)``; returns the brackets still active (phase 1) or ``idx``.
    """
    lib = _library()
    assert lib is not None
    ints, cplx = (idx, brackets[0]), model[:2]
    floats = (*brackets[1:], model[2], *steps)
    if not (
        all(v.flags.c_contiguous for v in (*ints, *cplx, *floats))
        and all(v.dtype == np.int64 for v in ints)
        and all(v.dtype == np.complex128 for v in cplx)
        and all(v.dtype == np.float64 for v in floats)
    ):
        raise ValueError("fm_cross_step: C-contiguous int64 rows, complex mu and c, else float64")
    count = ctypes.c_longlong(0)
    lib.sw_fm_cross_step(
        phase, idx.size, model[0].shape[1], rtol, *map(_ptr, (idx, *brackets, *model, *steps)),
        ctypes.byref(count),
    )  # fmt: skip
    return idx[: count.value]
