"""Frequency-response metrics of many samples from shared poles and residues.

The fast engine decomposes each closed loop once; these helpers turn that one decomposition
into a channel's bandwidth and peak (:mod:`..batch_metrics`' certified algorithm), the phase
at 10 Hz and G(jω) at any frequency, falling back to direct solves where the modal form is
ill-conditioned, exactly as :class:`~swashlab.design.analysis.batch.BatchEvaluator` does.
"""

from __future__ import annotations

import math

import numpy as np

from swashlab.design.analysis import batch_metrics as bm
from swashlab.design.analysis.modal import direct_response

__all__ = ["CHANNEL_KEYS", "ModalStack", "channel_metrics", "dc_gain", "phase_from_dc"]

CHANNEL_KEYS = ("dc_gain", "bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz", "has_peak")
"""The per-channel metric keys (``<output>.<key>`` columns)."""


class ModalStack:
    """``G(jω) = d + Σ r_k/(jω − λ_k)`` from shared poles and residues; direct solves for the
    samples flagged ``direct`` (ill-conditioned eigenvectors), as BatchEvaluator does."""

    def __init__(self, a, lam, residues, direct) -> None:
        self.a, self.lam, self.residues, self.direct = a, lam, residues, direct

    def response(self, row: int, b, c, d, w: np.ndarray) -> np.ndarray:
        """G(jw) of output ``row`` for w of shape (N,) or (N, m), rad/s."""
        r = self.residues[:, row, :]
        w2 = w if w.ndim == 2 else w[:, None]
        g = d[:, None] + np.sum(
            r[:, None, :] / (1j * w2[:, :, None] - self.lam[:, None, :]), axis=2
        )
        idx = np.flatnonzero(self.direct)
        for j in range(w2.shape[1]) if idx.size else ():
            g[idx, j] = direct_response(self.a[idx], b[idx], c[idx], d[idx], w2[idx, j])
        return g if w.ndim == 2 else g[:, 0]


def dc_gain(A, b, c, d) -> np.ndarray:
    """``d − c A⁻¹ b`` per sample (nan where A is singular)."""
    try:
        return d - np.einsum("ij,ij->i", c, np.linalg.solve(A, b[:, :, None])[:, :, 0])
    except np.linalg.LinAlgError:
        out = np.full(A.shape[0], np.nan)
        for i in range(A.shape[0]):
            out[i] = bm.dc_gain_direct(A[i], b[i], c[i], float(d[i]))
        return out


def channel_metrics(A, b, c, d, lam, r, stable, modal_ok) -> tuple[dict[str, np.ndarray], int]:
    """:func:`~swashlab.design.analysis.batch_metrics.batch_frequency_metrics` from shared poles and
    residues ``r``: the same certified fast path, robust path and unstable handling."""
    N = A.shape[0]
    level_sq = 10.0 ** (-3.0 / 10.0)
    res = bm.empty_channel_metrics(N)
    unstable = np.flatnonzero(~stable)
    if unstable.size:
        res["dc_gain"][unstable] = dc_gain(A[unstable], b[unstable], c[unstable], d[unstable])
    fast = np.flatnonzero(stable & modal_ok)
    robust = list(np.flatnonzero(stable & ~modal_ok))
    if fast.size:
        every = fast.size == N
        sel = slice(None) if every else fast
        fres, failed = bm.certified_fast_path(lam[sel], r[sel], d[sel], level_sq)
        for key, val in fres.items():
            res[key][fast] = val
        robust.extend(fast[failed].tolist())
    for i in robust:
        one = bm.robust_sample(A[i], b[i], c[i], float(d[i]), level_sq)
        for key, val in one.items():
            if key in res:
                res[key][i] = val
    return res, len(robust)


def phase_from_dc(modal: ModalStack, row, b, c, d, dc, f_hz: float = 10.0) -> np.ndarray:
    """Phase at f_hz re the DC sign [deg], unwrapped on a log grid (as BatchEvaluator)."""
    n = b.shape[0]
    grid = np.tile(2 * np.pi * np.logspace(-3, math.log10(f_hz), 80), (n, 1))
    with np.errstate(invalid="ignore"):
        g = modal.response(row, b, c, d, grid) / np.sign(dc)[:, None]
    return np.degrees(np.unwrap(np.angle(g), axis=1)[:, -1])
