"""BLAS threads that follow the work: one thread for the small-matrix paths.

swashlab's matrices are tiny (n ≤ 20): a multi-threaded BLAS only wakes and synchronises its
threads for them, which makes one-at-a-time evaluations several times slower, worst on a busy
machine.  :func:`one_blas_thread` (a decorator or a context manager) limits BLAS and OpenMP to one
thread for its duration, through :mod:`threadpoolctl`, and restores the previous counts after.

* **Process-wide and counted.**  A BLAS thread count is a global of the loaded library, so the
  limit is too: the outermost entry (from any thread) sets it, the last exit restores it, and a
  nested or concurrent entry only counts (a lock and an integer: ≈5 µs, the outermost pair
  ≈60 µs, measured on this 2-core machine under a load of ~10).  While it is held, *all*
  (pthreads) BLAS calls of the process are single-threaded, which is what a thread pool of
  small-matrix work (the sweep's ``--threads``) needs: the pool uses the cores, never BLAS too.
  OpenMP counts are per thread: for an OpenMP library the limit holds in the entering thread.
* **A user's explicit setting is respected.**  A library whose thread count the user fixed by its
  environment variable (``OPENBLAS_NUM_THREADS``, ``GOTO_NUM_THREADS``, ``MKL_NUM_THREADS``,
  ``BLIS_NUM_THREADS`` or the ``OMP_NUM_THREADS`` they all fall back to; ``OMP_NUM_THREADS`` for
  OpenMP) is never touched: inside the limit it runs with exactly the count the user asked for.
* The environment is read and the loaded libraries are found when first used and again whenever
  the number of imported modules changes (a new extension module may bring a new library).
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar, overload

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread", "user_fixed"]

_P = ParamSpec("_P")
_R = TypeVar("_R")

_ENV = {
    "openblas": ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS"),
    "mkl": ("MKL_NUM_THREADS", "OMP_NUM_THREADS"),
    "blis": ("BLIS_NUM_THREADS", "OMP_NUM_THREADS"),
    "flexiblas": ("FLEXIBLAS_NUM_THREADS", "OMP_NUM_THREADS"),
}

_lock = threading.Lock()
_depth = 0
_saved: list[tuple[Callable[[int], Any], int]] = []
_libraries: list[tuple[Callable[[], int], Callable[[int], Any]]] = []
_key = -1


def user_fixed(internal_api: str) -> bool:
    """Did the environment fix the thread count of a library of this ``internal_api``?"""
    return any(os.environ.get(v) for v in _ENV.get(internal_api, ("OMP_NUM_THREADS",)))


def _setter(lib: Any) -> Callable[[int], Any]:
    """``lib``'s thread-count setter, callable from any thread.

    threadpoolctl ≥ 3.8 lets only one live Python thread set a process-wide (pthreads) OpenBLAS
    count and silently ignores the others; :data:`_lock` already serialises swashlab's settings,
    so use its unguarded setter, or else take that control for the one call and give it back.
    """
    real = getattr(lib, "_real_set_num_threads", None)
    if real is not None:
        return real
    release = getattr(type(lib), "clear_controlling_thread", None)
    if release is None:
        return lib.set_num_threads

    def set_num_threads(n: int) -> None:
        release(force=True)
        lib.set_num_threads(n)
        release()

    return set_num_threads


def _limited() -> list[tuple[Callable[[], int], Callable[[int], Any]]]:
    """``(get, set)`` of each loaded BLAS/OpenMP library swashlab may limit (rescanned when the
    number of imported modules changes)."""
    global _libraries, _key
    key = len(sys.modules)
    if key != _key:
        found = ThreadpoolController().select(user_api=["blas", "openmp"]).lib_controllers
        _libraries = [
            (lib.get_num_threads, _setter(lib)) for lib in found if not user_fixed(lib.internal_api)
        ]
        _key = key
    return _libraries


class _OneThread:
    """The counted process-wide limit (one shared, stateless instance)."""

    __slots__ = ()

    def __enter__(self) -> None:
        global _depth, _saved
        with _lock:
            _depth += 1
            if _depth == 1:
                try:
                    saved = [(set_, get()) for get, set_ in _limited()]
                    _saved = [(set_, n) for set_, n in saved if n != 1]
                    for set_, _ in _saved:
                        set_(1)
                except BaseException:
                    _depth -= 1
                    raise

    def __exit__(self, *exc: object) -> None:
        global _depth, _saved
        with _lock:
            _depth -= 1
            if _depth == 0:
                for set_, n in _saved:
                    set_(n)
                _saved = []


_ONE = _OneThread()


@overload
def one_blas_thread() -> _OneThread: ...
@overload
def one_blas_thread(fn: Callable[_P, _R]) -> Callable[_P, _R]: ...
def one_blas_thread(fn: Callable[_P, _R] | None = None) -> Any:
    """BLAS (and OpenMP) limited to one thread: ``with one_blas_thread():`` or ``@one_blas_thread``.

    Nesting is cheap (a counter), so decorated functions may call each other freely.
    """
    if fn is None:
        return _ONE

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with _ONE:
            return fn(*args, **kwargs)

    return wrapper
