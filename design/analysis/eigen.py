"""Batched eigen-decomposition of real state matrices with Eigen's ``EigenSolver``.

numpy.linalg.eig calls LAPACK's dgeev once per matrix; at the loops' size (13 states) much of
its time is the general code's overhead (workspace queries, paths written for large n). Here
each matrix is balanced with LAPACK dgebal's exact power-of-2 scaling (as dgeev does; without it
the eigenvectors of a badly scaled loop lose digits), then decomposed by Eigen's real Schur
solver (Hessenberg reduction, Francis double-shift QR, back substitution), compiled for at most
:data:`MAX_STATES` states without heap allocation: about 0.55 of numpy's time here
(``benchmarks/bench_sweep.py`` prints both). The results agree with numpy's to rounding
(tests/analysis/test_eigen.py): eigenvalues to ~1e-14·‖A‖, a backward error ‖AV − VΛ‖/‖A‖ of
~1e-14, unit-norm eigenvectors in numpy's complex form (a conjugate pair's columns p ± jq,
Im λ > 0 first), in another order and phase, which no metric depends on.

The solver is the extension ``_eigen_solver`` (``design/analysis/_eigen_solver.cpp``), built
at install from the headers of the cmeel-eigen build requirement and called through ctypes.
Without it (no C++ compiler at install), with ``SWASHLAB_NO_COMPILE=1`` or with the modal
kernels switched off (:func:`~.kernels.enabled`), :func:`eig` returns None and the caller uses
numpy.linalg.eig.
"""

from __future__ import annotations

import ctypes
import importlib.util
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from swashlab.design.analysis import kernels
from swashlab.design.analysis.arrays import ComplexArray as _C
from swashlab.design.analysis.arrays import FloatArray as _F

__all__ = ["MAX_STATES", "available", "eig", "enabled", "reason"]

MAX_STATES = 64
_lock = threading.Lock()
_state: dict[str, object] = {}


def _library() -> ctypes.CDLL | None:
    if "lib" not in _state:
        with _lock:
            if "lib" not in _state:
                lib, why = None, "the extension _eigen_solver was not built at install"
                spec = importlib.util.find_spec("swashlab.design.analysis._eigen_solver")
                if spec is not None and spec.origin:
                    try:
                        lib, why = ctypes.CDLL(spec.origin), ""
                        p, ll = ctypes.c_void_p, ctypes.c_longlong
                        lib.swashlab_eig.argtypes = [ll, ll, p, ll, p, p]
                        lib.swashlab_eig.restype = ctypes.c_int
                    except (OSError, AttributeError) as exc:
                        lib, why = None, f"the extension _eigen_solver does not load ({exc})"
                _state["lib"], _state["reason"] = lib, why
    return _state["lib"]  # type: ignore[return-value]


def available() -> bool:
    """Whether :func:`eig` decomposes with Eigen (else the callers use numpy.linalg.eig)."""
    return _state.get("on", True) and kernels.modal_available() and _library() is not None


def reason() -> str:
    """Why :func:`eig` is not in use ("" when it is)."""
    if not _state.get("on", True):
        return "switched off (eigen.enabled(False))"
    if not kernels.modal_available():
        return "the modal kernels are off: " + kernels.reason()
    _library()
    return str(_state["reason"])


@contextmanager
def enabled(on: bool) -> Iterator[None]:
    """Switch Eigen on or off inside a ``with`` block (numpy.linalg.eig when off).

    For comparisons and tests; process-wide, so not for use while other threads evaluate.
    """
    before = _state.get("on", True)
    _state["on"] = bool(on)
    try:
        yield
    finally:
        _state["on"] = before


def eig(a: _F) -> tuple[_C, _C] | tuple[_F, _F] | None:
    """``numpy.linalg.eig`` of a stack of real matrices ``a`` (N, n, n) with Eigen, or None.

    As numpy: complex ``(lam, v)``, or real arrays when no matrix of the stack has a complex
    pole. None (the caller asks numpy, which also raises its errors) where Eigen is not
    :func:`available`, for n above :data:`MAX_STATES`, a non-finite entry or a QR iteration
    that did not converge.
    """
    a = np.asarray(a)
    if a.ndim != 3 or a.shape[1] != a.shape[2] or not 0 < a.shape[-1] <= MAX_STATES:
        return None
    if not np.isrealobj(a) or not available():
        return None
    N, n, _ = a.shape
    item = np.dtype(np.float64).itemsize
    if a.dtype != np.float64 or a.strides[1:] != (n * item, item) or a.strides[0] % item:
        a = np.ascontiguousarray(a, dtype=np.float64)  # else the rows of a wider array, in place
    lam = np.empty((N, n), dtype=np.complex128)
    v = np.empty((N, n, n), dtype=np.complex128)
    lib = _library()
    assert lib is not None
    stride = a.strides[0] // item
    if lib.swashlab_eig(N, n, a.ctypes.data, stride, lam.ctypes.data, v.ctypes.data) != 0:
        return None
    if not lam.imag.any():
        return np.ascontiguousarray(lam.real), np.ascontiguousarray(v.real)
    return lam, v
