"""Progress of long work: one small interface that the optimisers, gain tables, sweeps and
studies call, which the command line renders on stderr and the Python API leaves silent.

Work reports through three methods of a :class:`Progress`:

- ``phase(name, total=None, unit="")``: a phase begins (``optuna-tpe``, 1024 trials);
- ``step(done, state=None, **shown)``: ``done`` of the phase's ``total`` so far, with named figures
  to show (``best="4.067 Hz"``, ``feasible=87``, ``iteration=12``); the renderer adds the elapsed
  time and an estimate of the time left; ``state`` is for callers of the older callback;
- ``note(text)``: one event (``ipopt start 2 of 8: Solve_Succeeded, 41 iterations, 4.067 Hz``).

:data:`SILENT` (the base class itself) shows nothing: the Python API's default. :class:`Lines`
writes to a stream (the CLI's stderr): every phase and note at once, steps at most once per
``interval`` seconds, one line each off a terminal and one rewritten line on a terminal.
:func:`as_progress` wraps the older callback ``f(done, total, state)``. Raising from any method
stops the work (Ctrl-C in a callback), as the callback did.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = [
    "SILENT",
    "Callback",
    "Lines",
    "Progress",
    "as_progress",
    "events_only",
    "iteration_listener",
    "shown_value",
]


class Progress:
    """What long work reports; this base class shows nothing (the Python API's default)."""

    def phase(self, name: str, total: int | None = None, unit: str = "") -> None:
        """A phase ``name`` of ``total`` ``unit`` (None: unknown) begins."""

    def step(self, done: int, state: Any = None, **shown: Any) -> None:
        """``done`` of the phase's total so far, with the figures ``shown`` beside it."""

    def note(self, text: str) -> None:
        """One event worth a line of its own."""


SILENT = Progress()


class Callback(Progress):
    """The older interface: ``function(done, total, state)`` after every step."""

    def __init__(self, function: Callable[[int, int, Any], None]) -> None:
        self.function = function
        self.total = 0

    def phase(self, name: str, total: int | None = None, unit: str = "") -> None:
        self.total = total or 0

    def step(self, done: int, state: Any = None, **shown: Any) -> None:
        self.function(done, self.total, state)


def as_progress(progress: Progress | Callable[[int, int, Any], None] | None) -> Progress:
    """``progress`` as a :class:`Progress`: None is :data:`SILENT`, a function a
    :class:`Callback`."""
    if progress is None:
        return SILENT
    if isinstance(progress, Progress):
        return progress
    return Callback(progress)


def shown_value(value: Any) -> str:
    """A figure as the renderer prints it: floats to 4 significant digits, nan as ``–``."""
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def _label(key: str) -> str:
    """A keyword's label: ``worst_sample`` reads ``worst sample``; other keys are as given."""
    return key.replace("_", " ") if key.isidentifier() else key


def _duration(seconds: float) -> str:
    if seconds < 100:
        return f"{seconds:.0f} s"
    if seconds < 6000:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class Lines(Progress):
    """Progress as text on ``stream``, each line stamped with the time since the start [s]."""

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        interval: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.interval = interval
        self.clock = clock
        self.started = clock()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.name, self.total, self.unit = "", None, ""
        self.phase_started = self.started
        self.last = -math.inf
        self.pending = False  # a step line is on screen without its newline (terminal only)

    def _write(self, text: str, *, final: bool) -> None:
        stamp = f"[{self.clock() - self.started:7.1f} s] "
        if self.tty:
            end = "\n" if final else ""
            self.stream.write(f"\r{stamp}{text}\x1b[K{end}")
            self.pending = not final
        else:
            self.stream.write(f"{stamp}{text}\n")
        self.stream.flush()
        self.last = self.clock()

    def _close_line(self) -> None:
        if self.pending:
            self.stream.write("\n")
            self.pending = False

    def phase(self, name: str, total: int | None = None, unit: str = "") -> None:
        self._close_line()
        self.name, self.total, self.unit = name, total, unit
        self.phase_started = self.clock()
        size = f": {total} {unit}".rstrip() if total is not None else ""
        self._write(f"{name}{size}", final=True)

    def step(self, done: int, state: Any = None, **shown: Any) -> None:
        now = self.clock()
        last = self.total is not None and done >= self.total
        if now - self.last < self.interval and not last:
            return
        text = self.name + (f" {done}/{self.total} {self.unit}".rstrip() if self.total else "")
        parts = [f"{_label(key)} {shown_value(value)}" for key, value in shown.items()]
        elapsed = now - self.phase_started
        if self.total and 0 < done < self.total and elapsed > 0:
            parts.append(f"ETA {_duration(elapsed / done * (self.total - done))}")
        self._write(", ".join([text, *parts]), final=False)

    def note(self, text: str) -> None:
        self._close_line()
        self._write(text, final=True)


def events_only(progress: Progress) -> Progress:
    """``progress`` for work that is not the caller's batches: :data:`SILENT` for an older
    :class:`Callback` (it counts one search's batches), ``progress`` itself otherwise."""
    return SILENT if isinstance(progress, Callback) else progress


def iteration_listener(
    progress: Progress, done: int, name: str, *, scale: float = 1.0, **shown: Any
) -> Callable[[int, float], None]:
    """A solver's per-iteration callback ``f(k, value)``: a step at ``done`` showing ``shown``,
    the iteration ``k`` and, as ``name``, ``value × scale`` in Hz (IPOPT's bandwidth objective)."""

    def listener(k: int, value: float) -> None:
        progress.step(done, **shown, iteration=k, **{name: f"{value * scale:.4g} Hz"})

    return listener
