"""Unit factors and the scales of the models' states, defined once for models and design.

Everything inside swashlab is SI; these convert at the edges (L/min is the hydraulics'
everyday flow unit) and scale the states CasADi integrates so that they are of order one.

>>> 59.2 * L_PER_MIN_TO_M3_PER_S * M3_PER_S_TO_L_PER_MIN
59.2
"""

from __future__ import annotations

__all__ = [
    "L_PER_MIN_TO_M3_PER_S",
    "M3_PER_S_TO_L_PER_MIN",
    "POSITION_SCALE",
    "PRESSURE_SCALE",
    "VELOCITY_SCALE",
]

M3_PER_S_TO_L_PER_MIN = 6e4
"""Multiply a flow in m³/s by this to get L/min."""
L_PER_MIN_TO_M3_PER_S = 1e-3 / 60.0
"""Multiply a flow in L/min by this to get m³/s."""

POSITION_SCALE = 1e-2
"""m per unit of a scaled position state: positions are integrated in cm."""
VELOCITY_SCALE = 1e-1
"""m/s per unit of a scaled velocity state: velocities in dm/s."""
PRESSURE_SCALE = 1e7
"""Pa per unit of a scaled pressure state: pressures in 100 bar."""
