"""The one stability test and the one conditioning rule of every swashlab evaluator.

Every evaluator (the exact one-system metrics, the batched evaluator, the sweep engine, the
Lyapunov certificate's nominal check) decides "stable?" with :func:`stable_poles` (or
:func:`is_stable` for one matrix), so two evaluators cannot disagree about the same marginal
sample, and "may the modal form be trusted?" by comparing the eigenvector condition number κ
(:func:`condition_number`, or its cheap bounds :func:`condition_bounds`) with one of the named
thresholds, each for its own purpose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ENVELOPE_KAPPA_MAX",
    "EXACT_KAPPA_MAX",
    "MODAL_KAPPA_MAX",
    "RESPONSE_KAPPA_MAX",
    "STABILITY_RTOL",
    "condition_bounds",
    "condition_number",
    "is_stable",
    "stable_poles",
]

STABILITY_RTOL = 1e-8
"""Stable iff ``max Re λ < −STABILITY_RTOL·max|λ|``.

A relative test, because a computed eigenvalue carries an error ``O(ε·ρ(A))`` (ρ the spectral
radius): an integrator comes out as ``±1e-16·ρ``, a Jordan pair at the origin as
``±O(√ε·ρ) ≈ 1e-8·ρ``. A pole within ``1e-8·ρ`` of the imaginary axis is therefore
indistinguishable from a marginal one and is reported unstable by every evaluator."""

EXACT_KAPPA_MAX = 1e4
"""κ up to which the exact one-system metrics evaluate G(jω) from poles and residues.

They are the reference the batched engines are tested against, so they keep the modal error
``κ·ε`` below ~2e-12 relative; above, they use back substitution in the Schur form. Tested on
the exact κ of :func:`condition_number`."""

MODAL_KAPPA_MAX = 1e6
"""κ above which the batched engines do not compute the certified metrics from the modal form.

The certified bandwidth, peak and phase margin bound the *computed* modal model exactly; its
distance from the true system grows like ``κ·ε`` and reaches 1e-5 relative on near-defective
samples with κ ≈ 1e7. A sample whose κ is certainly above 1e6 (the lower bound of
:func:`condition_bounds`) takes the dense-grid robust path or the exact phase margin."""

RESPONSE_KAPPA_MAX = 1e8
"""κ from which the batched engines compute single G(jω) values (phase, usage) by direct solves.

Only a sample whose κ is certainly below 1e8 (the upper bound of :func:`condition_bounds`)
reads them off the modal form; the others solve ``(jωI − A) x = b`` per value."""

ENVELOPE_KAPPA_MAX = 1e10
"""κ below which the exact step metrics bound the transient by the modal envelope
``Σ |ρ_k| e^{Re λ_k t}`` to choose their horizon; above, a conservative horizon is used.
Tested on the exact κ of :func:`condition_number`."""


def is_stable(a: ArrayLike, rtol: float = STABILITY_RTOL) -> bool:
    """Asymptotic stability of the square matrix ``a``: ``max Re λ < −rtol·max|λ|``.

    Integrators (computed as ``±ε``) and undamped modes are *not* stable; a 0×0 ``a`` (a pure
    gain) is stable. :func:`swashlab.design.analysis.metrics.is_stable` is this test with the
    input validation of the one-system metrics.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"A must be a square 2-D array, got shape {a.shape}")
    if a.shape[0] == 0:
        return True
    return bool(stable_poles(np.linalg.eigvals(a), rtol))


def stable_poles(lam: NDArray[np.complex128], rtol: float = STABILITY_RTOL) -> NDArray[np.bool_]:
    """Stability of each row of eigenvalues ``lam`` (shape (..., n)): see :data:`STABILITY_RTOL`.

    A system without states (n = 0) is stable.
    """
    lam = np.asarray(lam)
    if lam.shape[-1] == 0:
        return np.ones(lam.shape[:-1], dtype=bool)
    return lam.real.max(axis=-1) < -rtol * np.abs(lam).max(axis=-1)


def condition_number(v: NDArray[np.complex128]) -> float:
    """κ = ‖V‖₂‖V⁻¹‖₂, the condition number of an eigenvector matrix (inf if singular).

    The one κ of swashlab: the factor by which rounding in the eigen-decomposition is amplified
    in the modal sum ``Σ r_k/(s − λ_k)``. Exact (an SVD); the batched engines bracket it with
    :func:`condition_bounds` instead.
    """
    return float(np.linalg.cond(v))


def condition_bounds(
    v: NDArray[np.complex128], v_inv: NDArray[np.complex128]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bounds ``(‖V‖_F‖V⁻¹‖_F / n, ‖V‖_F‖V⁻¹‖_F)`` of κ for each matrix of a stack (..., n, n).

    ``‖V‖_F‖V⁻¹‖_F / n ≤ κ ≤ ‖V‖_F‖V⁻¹‖_F``: cheap from the inverse every modal evaluation needs
    anyway, where an SVD per sample would cost as much as the metrics.
    """
    high = _frobenius(v) * _frobenius(v_inv)
    return high / v.shape[-1], high


def _frobenius(m: NDArray[np.complex128]) -> NDArray[np.float64]:
    flat = np.ascontiguousarray(m).reshape(*m.shape[:-2], -1)
    flat = flat.astype(np.complex128, copy=False).view(np.float64)
    return np.sqrt(np.einsum("...i,...i->...", flat, flat))
