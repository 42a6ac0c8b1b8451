"""The largest counts and sizes a user's file or flag may ask for, each with its reason.

A budget beyond these is not a bigger experiment but a typo (``trials = 10**15``) that would
run until killed and fill the disk; it is refused in milliseconds with one line naming the field
and the limit. The limits are chosen from what this 2-core machine and a cluster can do:
a cluster-day of the fastest evaluation, and a memory use that fits one node.
The physical ranges of the command line's numbers (:data:`RANGES`, :func:`stroke_range`) are
here too, so that every command checks a flag the same way. Base layer (imports only the error
classes of swashlab). ``docs/study-format.md``, ``docs/sweep-format.md`` and
``docs/gain-tables.md`` state them for users.

>>> MAX_TRIALS, LIMITS["trials"].value
(1000000, 1000000)
"""

from __future__ import annotations

import math
from typing import NamedTuple

from swashlab.models.errors import BadInput

__all__ = [
    "LIMITS",
    "MAX_BATCH_SIZE",
    "MAX_CHUNK",
    "MAX_FILE_BYTES",
    "MAX_GRID_POINTS",
    "MAX_ITER",
    "MAX_LINE_CHARS",
    "MAX_MESSAGE_CHARS",
    "MAX_NESTING",
    "MAX_ROBUST_SAMPLES",
    "MAX_SCHEDULE_POINTS",
    "MAX_STARTS",
    "MAX_SWEEP_SAMPLES",
    "MAX_TABLE_BYTES",
    "MAX_TRIALS",
    "MAX_WORKERS",
    "RANGES",
    "Limit",
    "Range",
    "stroke_range",
]


class Limit(NamedTuple):
    """One count limit: its value and why it is that."""

    value: int
    reason: str


MAX_TRIALS = 1_000_000
"""Optuna trials of a study: at ~1 ms a batched trial that is ~20 min here and a cluster-day with
a shared storage; the journal (~1 KB a trial) stays under 1 GB."""
MAX_BATCH_SIZE = 4096
"""Trials asked and evaluated at once: one batch of the BatchEvaluator holds ~1 MB of matrices
per design; 4096 fills ~4 GB, a node's share, and more never run (asked, never told)."""
MAX_STARTS = 1000
"""IPOPT starts: each takes seconds to a minute; 1000 is a cluster-day."""
MAX_ITER = 100_000
"""IPOPT iterations per start: IPOPT converges in tens to hundreds; more is a runaway."""
MAX_ROBUST_SAMPLES = 1024
"""Plant samples of a multi-model (``[robust]``) design: each one is a model in every IPOPT
evaluation, so the time grows linearly; 1024 is hours a start."""
MAX_SWEEP_SAMPLES = 10_000_000
"""Samples of a sweep (drawn, or ``grid_points^d`` / ``2^d``): 1e6 take ~55 s here; 1e7 is the
most a sweep's sample store (~100 B a sample per metric) holds in a node's memory."""
MAX_GRID_POINTS = 1000
"""Grid points along one swept parameter (and operating points of a schedule): the product is
bounded by :data:`MAX_SWEEP_SAMPLES` too."""
MAX_SCHEDULE_POINTS = 1000
"""Operating points of a gain schedule: one IPOPT optimisation each (seconds to minutes)."""
MAX_CHUNK = 1_000_000
"""Sweep samples per chunk: a chunk's matrices (~1 KB a sample) must fit memory (~1 GB)."""
MAX_WORKERS = 256
"""Threads or worker processes: more than a large node's cores only thrashes."""

MAX_FILE_BYTES = 1_000_000
"""A study, sweep or schedule file (TOML): the shipped ones are under 10 KB; 1 MB is checked
before parsing so that a huge file is refused at once, not after minutes."""
MAX_TABLE_BYTES = 64_000_000
"""A gain-table file (CSV, JSON, MAT): 1000 rows of a few hundred columns, with room."""
MAX_NESTING = 32
"""Nested arrays/tables of a TOML or JSON file: the formats need 3; deep nesting would exhaust
the parser's recursion."""
MAX_MESSAGE_CHARS = 400
"""The longest problem of a one-line error message: a matrix or long value is summarised."""
MAX_LINE_CHARS = 1000
"""The longest error line the command line prints (file path and field included)."""

LIMITS: dict[str, Limit] = {
    "trials": Limit(MAX_TRIALS, "a cluster-day of batched trials; a journal under 1 GB"),
    "batch_size": Limit(MAX_BATCH_SIZE, "one batch's matrices fit a node's memory"),
    "starts": Limit(MAX_STARTS, "IPOPT starts: a cluster-day"),
    "max_iter": Limit(MAX_ITER, "IPOPT converges in hundreds of iterations"),
    "samples": Limit(MAX_SWEEP_SAMPLES, "a sweep's sample store fits a node's memory"),
    "robust_samples": Limit(MAX_ROBUST_SAMPLES, "each sample is a model in every evaluation"),
    "grid_points": Limit(MAX_GRID_POINTS, "per parameter; the product obeys samples too"),
    "schedule_points": Limit(MAX_SCHEDULE_POINTS, "one optimisation per operating point"),
    "chunk": Limit(MAX_CHUNK, "a chunk's matrices fit memory"),
    "workers": Limit(MAX_WORKERS, "more than a node's cores only thrashes"),
    "file_bytes": Limit(MAX_FILE_BYTES, "checked before parsing: refused at once"),
    "table_bytes": Limit(MAX_TABLE_BYTES, "1000 rows of a few hundred columns, with room"),
    "nesting": Limit(MAX_NESTING, "the formats need 3; deeper exhausts the parser"),
}
"""Every limit by the name of the field or flag it bounds."""


class Range(NamedTuple):
    """The physical range of a number a flag gives: ``low``/``high`` in ``unit`` (None: no
    bound), ``low_open`` when ``low`` itself is refused, and why the range is that."""

    low: float | None
    high: float | None
    unit: str
    reason: str
    low_open: bool = False

    def text(self) -> str:
        """The range as a message states it: ``in (0, 600] s``, ``within ±0.04 m``, ``finite``."""
        unit = f" {self.unit}" if self.unit else ""
        low, high = _shown(self.low), _shown(self.high)
        if self.low is None and self.high is None:
            return "a finite number"
        if self.high is None:
            return f"{'>' if self.low_open else '>='} {low}{unit}"
        if self.low is None:
            return f"<= {high}{unit}"
        if self.low == -self.high and not self.low_open:
            return f"within ±{high}{unit}"
        return f"in {'(' if self.low_open else '['}{low}, {high}]{unit}"

    def check(self, flag: str, value: float) -> float:
        """``value`` if finite and inside the range, else one line naming ``flag`` and it."""
        low_ok = self.low is None or (value > self.low if self.low_open else value >= self.low)
        if not (math.isfinite(value) and low_ok and (self.high is None or value <= self.high)):
            why = f" ({self.reason})" if self.reason else ""
            raise BadInput(f"{flag}: must be {self.text()}{why}, got {_shown(value)}")
        return value


def _shown(value: float | None) -> str:
    return str(value) if value is None or isinstance(value, int) else f"{value:g}"


def stroke_range(stroke_m: float, *, amplitude: bool = False) -> Range:
    """Pilot inputs and FCA displacements within ``±stroke_m`` (the piston's half stroke);
    an ``amplitude`` in (0, stroke_m]."""
    reason = f"the FCA's ±{stroke_m * 1e3:g} mm stroke"
    if amplitude:
        return Range(0.0, stroke_m, "m", reason, low_open=True)
    return Range(-stroke_m, stroke_m, "m", reason)


RANGES: dict[str, Range] = {
    "duration_s": Range(0.0, 600.0, "s", "a bench test runs 30 s; longer is a runaway", True),
    "damping_ratio": Range(0.0, 100.0, "", "a damping ratio: 7 as printed, 0.7 intended", True),
    "side_m": Range(0.0, 10.0, "m", "the swashplate's side length, 0.6 m on the thesis rig", True),
    "percent": Range(0.0, 99.0, "%", "±100 % or more takes a parameter to zero or below"),
    "decay_steps": Range(0, 60, "", "bisection halvings: 60 reach double precision"),
    "next_tests": Range(0, 100, "", "bench tests proposed; each one is a day on the rig"),
    "seed": Range(0, 2**32 - 1, "", "a random seed: a non-negative 32-bit integer"),
    "row": Range(0, MAX_SCHEDULE_POINTS - 1, "", "a gain table's row index"),
    "samples": Range(0, MAX_SWEEP_SAMPLES, "", LIMITS["samples"].reason),
    "value": Range(None, None, "", ""),
}
"""The physical range of every command-line number by what it is (the stroke-bound ones come
from :func:`stroke_range` with the design's stroke): ``RANGES[key].check(flag, value)``."""
