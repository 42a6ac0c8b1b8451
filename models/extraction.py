"""Amplitude and phase of a sine test: the fundamental fitted over whole cycles.

The thesis measures each bench sine test cycle by cycle (peaks for the amplitude, zero crossings
for the phase, averaged over the cycles, 3.1.4.2). swashlab extracts the same two numbers as
the least-squares fit of ``c + a·sin(ωt) + b·cos(ωt)`` to the samples of the last whole cycles
after the transient: the window ends at the last sample and spans the largest whole number of
periods that fits after ``settle_s``. Over whole cycles of uniform samples that fit is the
discrete Fourier coefficient at the test frequency, so harmonics (valve saturation, end stops)
and the mean do not leak into it, and the peak-based figure of the thesis equals it for a
clean sine. The response of an output to an input is the ratio of their fundamentals (phasors
a + j·b of ``R·sin(ωt + φ)``), computed on the same window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import BadInput

__all__ = ["Fundamental", "fundamental", "response"]


@dataclass(frozen=True)
class Fundamental:
    """``offset + amplitude·sin(2π·f·t + phase_rad)`` fitted on [start_s, end_s] (cycles)."""

    frequency_hz: float
    amplitude: float
    phase_rad: float
    offset: float
    cycles: int
    start_s: float
    end_s: float

    @property
    def phasor(self) -> complex:
        return self.amplitude * complex(math.cos(self.phase_rad), math.sin(self.phase_rad))


def _window(time: np.ndarray, frequency_hz: float, settle_s: float) -> tuple[np.ndarray, int]:
    if frequency_hz <= 0 or not math.isfinite(frequency_hz):
        raise BadInput(f"frequency: must be > 0 Hz, got {frequency_hz!r}")
    period = 1.0 / frequency_hz
    end = float(time[-1])
    cycles = math.floor((end - settle_s) / period + 1e-9)
    if cycles < 1:
        raise BadInput(
            f"sine fit: no whole cycle of {frequency_hz:g} Hz between {settle_s:g} s and {end:g} s"
        )
    start = end - cycles * period
    return (time >= start - 1e-12 * max(1.0, end)), cycles


def fundamental(
    time: np.ndarray, signal: np.ndarray, frequency_hz: float, *, settle_s: float = 0.0
) -> Fundamental:
    """The fundamental of ``signal`` at ``frequency_hz`` over the last whole cycles after
    ``settle_s`` [s] (see the module docstring)."""
    time = np.asarray(time, float)
    signal = np.asarray(signal, float)
    mask, cycles = _window(time, frequency_hz, settle_s)
    t, y = time[mask], signal[mask]
    w = 2 * np.pi * frequency_hz
    basis = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    c, a, b = np.linalg.lstsq(basis, y, rcond=None)[0]
    return Fundamental(
        frequency_hz=float(frequency_hz),
        amplitude=float(math.hypot(a, b)),
        phase_rad=float(math.atan2(b, a)),
        offset=float(c),
        cycles=cycles,
        start_s=float(t[0]),
        end_s=float(t[-1]),
    )


def response(
    time: np.ndarray,
    output: np.ndarray,
    input: np.ndarray,
    frequency_hz: float,
    *,
    settle_s: float = 0.0,
) -> complex:
    """Output-over-input ratio of the fundamentals at ``frequency_hz`` (complex gain)."""
    y = fundamental(time, output, frequency_hz, settle_s=settle_s)
    u = fundamental(time, input, frequency_hz, settle_s=settle_s)
    if u.amplitude == 0:
        raise BadInput("sine fit: the input has no component at the test frequency")
    return y.phasor / u.phasor
