"""The physical ranges of command-line numbers (:mod:`swashlab.design.limits`): their bounds,
open ends, messages, and the stroke taken from the datasheet."""

from __future__ import annotations

import math

import pytest

from swashlab.design.limits import RANGES, Range, stroke_range
from swashlab.models.errors import BadInput
from swashlab.models.parameters import thesis


def test_the_stroke_range_is_the_datasheets_half_stroke():
    stroke = thesis().piston_half_stroke
    assert stroke == 0.04  # thesis table 3.5's ±40 mm; the fuzz tables' messages rely on it
    pilot, amplitude = stroke_range(stroke), stroke_range(stroke, amplitude=True)
    for value in (-stroke, 0.0, stroke):
        assert pilot.check("--col", value) == value
    for value in (math.nextafter(stroke, 1), -0.05, math.nan, math.inf):
        with pytest.raises(BadInput, match=r"^--col: must be within ±0.04 m \(the FCA's ±40 mm"):
            pilot.check("--col", value)
    assert amplitude.check("--amplitude", stroke) == stroke
    for value in (0.0, -0.01, math.nextafter(stroke, 1), math.nan):
        with pytest.raises(BadInput, match=r"^--amplitude: must be in \(0, 0.04\] m"):
            amplitude.check("--amplitude", value)


@pytest.mark.parametrize("key", list(RANGES))
def test_every_range_takes_its_ends_and_refuses_beyond_them(key):
    r = RANGES[key]
    assert r.reason or key == "value"
    inside = [v for v in (r.low, r.high) if v is not None and not (v == r.low and r.low_open)]
    for value in inside or [0.0, -1e300, 1e300]:
        assert r.check("--x", value) == value
    beyond = [math.nan, math.inf, -math.inf]
    if r.low is not None:
        beyond.append(r.low if r.low_open else r.low - 1)
    if r.high is not None:
        beyond.append(r.high + 1)
    for value in beyond:
        with pytest.raises(BadInput) as exc:
            r.check("--x", value)
        assert str(exc.value).startswith(f"--x: must be {r.text()}")


def test_range_text():
    assert Range(0.0, 600.0, "s", "why", low_open=True).text() == "in (0, 600] s"
    assert Range(0, 60, "", "why").text() == "in [0, 60]"
    assert Range(0.0, None, "m", "why", low_open=True).text() == "> 0 m"
    assert Range(None, None, "", "").text() == "a finite number"
