"""Independent work on the machine's second core: a forked child computes, the parent reads.

The main job's slow parts are independent, deterministic computations (IPOPT starts, exact
evaluations of different designs, the report's nonlinear verification beside its figures). A
child forked after the imports shares the parent's compiled functions for free (spawning a new
interpreter would import and compile everything again), computes its part and sends the pickled
result through a pipe. Whatever process computes a value, the value is the same: the results are
bit-identical to a serial run, only the wall time changes.

The parent runs the work itself instead when forking would be unsafe or useless: no ``os.fork``
(Windows), one usable core, other Python threads alive (a fork copies their locks held), inside a
forked child already, the machine already busy (a 1-minute load average of at least the usable
cores: then no core is free, and the forks' own cost, about a third more CPU time in the main
job's run, measured at load 9-11, makes it slower), or ``SWASHLAB_FORK=0`` in the environment
(``SWASHLAB_FORK=1`` forks whatever the load: what the tests use).
"""

from __future__ import annotations

import gc
import os
import pickle
import signal
import threading
from collections.abc import Callable, Sequence
from typing import Any, Generic, TypeVar

__all__ = ["FORK_ENV", "Pending", "can_fork", "fork_map", "in_child", "start"]

FORK_ENV = "SWASHLAB_FORK"
"""Environment variable: ``0`` runs every part in the calling process (serial), ``1`` forks
whatever the load; unset (or anything else): forks when a core is free."""

T = TypeVar("T")
R = TypeVar("R")

_IN_CHILD = False


def in_child() -> bool:
    """Whether this process is a child forked by :func:`start` (its progress lines would
    interleave with the parent's)."""
    return _IN_CHILD


def can_fork() -> bool:
    """Whether :func:`start` forks: ``os.fork`` exists, two or more cores are usable, no other
    Python thread runs, this is not a forked child, and ``SWASHLAB_FORK`` is ``1``, or is not
    ``0`` and the 1-minute load average is below the usable cores (a core is free)."""
    setting = os.environ.get(FORK_ENV, "").strip()
    if _IN_CHILD or setting == "0" or not hasattr(os, "fork"):
        return False
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    if cores < 2 or threading.active_count() != 1:
        return False
    return setting == "1" or os.getloadavg()[0] < cores


def _die_with(parent: int) -> None:
    """Linux: this child is killed when ``parent`` dies (a ``kill -9`` of a run or report
    leaves no child behind to write into a folder the next run removes)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux
        return
    if os.getppid() != parent:  # the parent died before prctl
        os._exit(1)


class Pending(Generic[R]):
    """The result of ``fn(*args)``: computed by a forked child, or by :meth:`result` itself
    when the call did not fork."""

    def __init__(self, fn: Callable[..., R], args: tuple) -> None:
        self._fn, self._args = fn, args
        self._pid: int | None = None
        self._fd: int | None = None
        self._done = False
        self._value: Any = None
        if can_fork():
            self._fork()

    def _fork(self) -> None:
        global _IN_CHILD
        read, write = os.pipe()
        parent = os.getpid()
        gc.freeze()  # the child's collections then skip the parent's objects (no copied pages)
        try:
            pid = os.fork()
        except BaseException:
            gc.unfreeze()
            raise
        if pid != 0:
            gc.unfreeze()
        if pid == 0:  # the child: compute, send, leave without the parent's exit handlers
            code = 0
            try:
                os.close(read)
                _IN_CHILD = True
                _die_with(parent)
                try:
                    payload = pickle.dumps((True, self._fn(*self._args)), protocol=5)
                except BaseException as exc:  # the parent raises it
                    try:
                        payload = pickle.dumps((False, exc), protocol=5)
                    except Exception:  # an exception that does not pickle
                        payload = pickle.dumps((False, RuntimeError(repr(exc))), protocol=5)
                with os.fdopen(write, "wb") as out:
                    out.write(payload)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        os.close(write)
        self._pid, self._fd = pid, read

    @property
    def forked(self) -> bool:
        """Whether a child computes the result."""
        return self._pid is not None

    def result(self) -> R:
        """The value (or the exception the work raised, raised here)."""
        if not self._done:
            if self._pid is None:
                self._value = (True, self._fn(*self._args))
            else:
                with os.fdopen(self._fd, "rb") as pipe:
                    data = pipe.read()
                self._fd = None
                _, status = os.waitpid(self._pid, 0)
                self._pid = None
                if not data:
                    raise RuntimeError(f"forked worker died (wait status {status})")
                self._value = pickle.loads(data)
            self._done = True
            self._fn = self._args = None
        ok, value = self._value
        if not ok:
            raise value
        return value

    def __del__(self) -> None:
        self.cancel()

    def cancel(self) -> None:
        """Stop the child (the parent gave up on the result, e.g. on an error of its own)."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            self._pid = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def start(fn: Callable[..., R], *args: Any) -> Pending[R]:
    """Start ``fn(*args)`` in a forked child (when :func:`can_fork`); read it with
    :meth:`Pending.result`, or stop it with :meth:`Pending.cancel`."""
    return Pending(fn, args)


def _each(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    return [fn(item) for item in items]


def fork_map(fn: Callable[[T], R], items: Sequence[T], *, processes: int = 8) -> list[R]:
    """``[fn(x) for x in items]`` over up to ``processes`` processes: this one computes the
    first item, a forked child each next one (with more items than processes, process k takes
    items k, k + p, ...). More processes than cores is deliberate: the work's costs are not
    known in advance (one IPOPT start may take three times another), and the kernel's time
    sharing then ends the whole near max(total / cores, longest item). The list comes back in
    the order of ``items``."""
    items = list(items)
    count = min(len(items), max(processes, 1))
    if count < 2 or not can_fork():
        return _each(fn, items)
    children: list[Pending] = []
    try:
        for k in range(1, count):
            children.append(start(_each, fn, items[k::count]))
        parts = [_each(fn, items[0::count])] + [child.result() for child in children]
    except BaseException:
        for child in children:
            child.cancel()
        raise
    return [parts[i % count][i // count] for i in range(len(items))]
