"""Sine extraction: the fundamental over whole cycles after the transient (models.extraction)."""

import math

import numpy as np
import pytest

from swashlab.models.errors import BadInput
from swashlab.models.extraction import fundamental, response


def test_recovers_a_known_sine_after_a_transient_to_1e_6():
    f, amplitude, phase, offset = 3.472, 0.0123, math.radians(-37.89), 2e-3
    t = np.linspace(0.0, 10.0, 4001)
    clean = offset + amplitude * np.sin(2 * np.pi * f * t + phase)
    # a start-up transient that is over before the window (5 s settle)
    signal = clean + 0.05 * np.exp(-t / 0.05) * np.cos(2 * np.pi * 40 * t)
    fit = fundamental(t, signal, f, settle_s=5.0)
    assert fit.amplitude == pytest.approx(amplitude, abs=1e-6 * amplitude)
    assert fit.phase_rad == pytest.approx(phase, abs=1e-6)
    assert fit.offset == pytest.approx(offset, abs=1e-9)
    # whole cycles only: 5 s at 3.472 Hz holds 17 of them, ending at the last sample
    assert fit.cycles == math.floor(5.0 * f)
    assert fit.end_s == 10.0
    assert fit.end_s - fit.start_s == pytest.approx(fit.cycles / f, abs=10.0 / 4000)


def test_response_is_the_ratio_of_the_fundamentals():
    f = 0.868
    t = np.linspace(0.0, 30.0, 6001)
    u = 0.01 * np.sin(2 * np.pi * f * t)
    lag = math.radians(7.51)
    y = -1.5 * 10 ** (-0.19 / 20) * 0.01 * np.sin(2 * np.pi * f * t - lag)
    h = response(t, y, u, f, settle_s=15.0)
    assert 20 * math.log10(abs(h) / 1.5) == pytest.approx(-0.19, abs=1e-6)
    assert -math.degrees(np.angle(-h)) == pytest.approx(7.51, abs=1e-6)


def test_harmonics_do_not_leak_into_the_fundamental_over_whole_cycles():
    f = 1.0
    t = np.linspace(0.0, 8.0, 8001)
    y = np.sin(2 * np.pi * f * t) + 0.3 * np.sin(3 * 2 * np.pi * f * t + 0.4)
    fit = fundamental(t, y, f, settle_s=2.0)
    # 6 whole cycles of 1000 samples each: the third harmonic is orthogonal to within 1/1000
    assert fit.amplitude == pytest.approx(1.0, abs=1e-3)


def test_no_whole_cycle_is_an_error_naming_it():
    t = np.linspace(0.0, 1.0, 101)
    with pytest.raises(BadInput, match="no whole cycle"):
        fundamental(t, np.sin(t), 0.217, settle_s=0.5)
