"""Load metrics of the linear loop: the FCA's dynamic stiffness |F_ext/x_p|(jω).

Stiffness against the load is part of every flight-control actuator's specification: the force
amplitude that moves the cylinder by a unit amplitude at a frequency, pilot at rest. Computed
from the design's closed-loop linear model (``F_ext`` acts on the outermost mass, as in the
plant), its minimum over any band (:func:`~swashlab.design.analysis.load.band_minimum`, the
study metrics' algorithm) and at any frequencies, and the rotor output's response |x_R/F_ext|
to the same load; ``swashlab verify`` and the report print it. The study metrics
(``load_stiffness_*``) are those of :mod:`swashlab.design.analysis.load`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.load import (
    LOAD_BAND_HZ,
    LOAD_POINTS,
    band_minimum,
    stiffness_function,
)
from swashlab.design.analysis.metrics import frequency_response
from swashlab.models.errors import BadInput
from swashlab.models.linear import StateSpaceData

__all__ = ["DEFAULT_BAND_HZ", "Stiffness", "dynamic_stiffness", "load_metrics"]

DEFAULT_BAND_HZ = LOAD_BAND_HZ
"""The band of the minimum: the pilot's and the rotor's frequencies (thesis 3.1.4.2, 4.4)."""


def dynamic_stiffness(
    design: Design, frequency_hz, output: str = "x_p", *, ss: StateSpaceData | None = None
) -> np.ndarray:
    """|F_ext / output|(j2πf) [N/m] of the closed loop, pilot at rest (``ss``: the design's
    state space, when the caller has it)."""
    ss = ss if ss is not None else design.state_space()
    a, b, c, d = ss.channel(output, "F_ext")
    g = frequency_response(a, b, c, d, np.asarray(frequency_hz, float))
    with np.errstate(divide="ignore"):
        return 1.0 / np.abs(g)


@dataclass(frozen=True)
class Stiffness:
    """Minimum dynamic stiffness over a band and its frequency; stiffness at named frequencies."""

    min_n_per_m: float
    min_frequency_hz: float
    at_hz: dict[float, float]
    rotor_compliance_m_per_n: dict[float, float]


def load_metrics(
    design: Design,
    *,
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ,
    frequencies_hz: tuple[float, ...] = (),
    points: int = LOAD_POINTS,
    ss: StateSpaceData | None = None,
) -> Stiffness:
    """The design's load metrics (see the module docstring); ``ss``: the design's state space,
    when the caller has it."""
    ss = ss if ss is not None else design.state_space()
    low, high = band_hz
    if not (0 < low < high and math.isfinite(high)):
        raise BadInput(f"band: expected 0 < low < high, got {band_hz}")
    # the band minimum on the modal core, decomposed once (~11x faster than a solve per call)
    k_min, f_min = band_minimum(stiffness_function(ss, "x_p"), 1, (float(low), float(high)), points)
    k_min, f_min = float(k_min[0]), float(f_min[0])
    at = {
        float(fr): float(v)
        for fr, v in zip(
            frequencies_hz, dynamic_stiffness(design, frequencies_hz, ss=ss), strict=True
        )
    }
    rotor = {}
    if design.rotor_output != "x_p" and frequencies_hz:
        values = 1.0 / dynamic_stiffness(design, frequencies_hz, design.rotor_output, ss=ss)
        rotor = {float(fr): float(v) for fr, v in zip(frequencies_hz, values, strict=True)}
    return Stiffness(k_min, f_min, at, rotor)
