"""Swashplate kinematics: pilot inputs, FCA displacements and swashplate attitude.

The stationary swashplate (SSP) is an equilateral triangle of side ``s`` held at its corners by
three flight control actuators (FCAs), 120° apart: 1 = Forward (F), 2 = Left (L), 3 = Right (R).
All arrays of per-FCA values have the FCAs on their first axis in that order (F, L, R).

Three coordinate sets are used, all in metres:

* pilot inputs ``(col, lon, lat)`` – the unit input "d" of thesis table 1.3, measured in metres
  of FCA (cylinder) displacement: ``D = MIXING @ (col, lon, lat)``. A pure ``lon = 15 mm`` moves
  the cylinders by (−30, +15, +15) mm, so ``col``/``lon``/``lat`` are *not* stick travel;
* FCA input-point displacements ``x_i`` at each FCA's lever (the "pilot input" of thesis
  table 3.7), with ``D = −(b/a)·x_i`` in steady state (thesis 3.1.4: −1 cm gives +1.5 cm);
* FCA cylinder displacements ``D`` (positive = extends, pushes the corner up).

Swashplate attitude (thesis eqs. 2.137–2.138, corrected), with circumradius ``R = s/√3`` and
triangle height ``3R/2``:

* pitch ``α = asin(((D2 + D3)/2 − D1)/(3R/2))``, positive for positive LON (forward FCA retracts),
  as in thesis 1.1.3.1 and fig. 1.5. *Erratum:* thesis eq. 2.137 takes the sign of
  ``D1 − (D2 + D3)/2``, which contradicts that convention;
* roll ``β = asin((D2 − D3)/s)``, positive for positive LAT. *Erratum:* thesis eq. 2.138 prints
  ``2|D2 − D3|/(√3·R)``, i.e. ``2|D2 − D3|/s`` – twice too large, and unsigned; the corrected
  form reproduces the thesis's own 2.86° for ±15 mm on a 600 mm side;
* heave ``λ = (D1 + D2 + D3)/3``, the vertical displacement of the plate's centroid.

α and β are the per-axis formulas of the thesis (each exact on its own axis); for combined
pitch and roll they are the usual decoupled approximation of the rigid-plate attitude.

>>> x = BENCH_STEP_TESTS["FWD_CYC"]          # pilot inputs at the FCA input points [m]
>>> D = fca_inputs_to_displacements(x)
>>> [round(float(d) * 1e3, 6) for d in D]    # FCA displacements [mm]
[-30.0, 15.0, 15.0]
>>> att = swashplate_attitude(D)
>>> round(att.pitch_deg, 2), round(att.roll_deg, 2)
(4.97, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import BadInput

__all__ = [
    "BENCH_STEP_TESTS",
    "DEFAULT_GEOMETRY",
    "MIXING",
    "SwashplateAttitude",
    "SwashplateGeometry",
    "fca_displacements_to_inputs",
    "fca_displacements_to_pilot",
    "fca_inputs_to_displacements",
    "pilot_to_fca_displacements",
    "pilot_to_fca_inputs",
    "swashplate_attitude",
]

FloatArray = NDArray[np.float64]


def _scalar(value: FloatArray) -> float | FloatArray:
    """A 0-d result as a plain ``float``, anything else unchanged."""
    return float(value) if np.ndim(value) == 0 else value


@dataclass(frozen=True)
class SwashplateGeometry:
    """Geometry of the stationary swashplate and of the FCA input levers (SI units)."""

    side_length: float = 0.600
    """Side length s of the equilateral SSP triangle, FCA to FCA [m] (thesis 3.2/3.3)."""

    lever_ratio_b_over_a: float = 1.5
    """Steady-state FCA gain |D/x_i| set by the feedback lever, b/a [-] (thesis 3.1.4)."""

    def __post_init__(self) -> None:
        for name, unit in (("side_length", " m"), ("lever_ratio_b_over_a", "")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise BadInput(f"parameter {name}: must be a number, got {value!r}")
            if not math.isfinite(value):
                raise BadInput(f"parameter {name}: must be finite, got {value!r}")
            if value <= 0:
                raise BadInput(f"parameter {name}: must be > 0{unit}, got {value!r}")

    @property
    def circumradius(self) -> float:
        """Distance R = s/√3 from the plate centre to each FCA attachment [m]."""
        return self.side_length / math.sqrt(3.0)

    @property
    def height(self) -> float:
        """Triangle height 3R/2: forward corner to the Left–Right side, the pitch arm [m]."""
        return 1.5 * self.circumradius


DEFAULT_GEOMETRY = SwashplateGeometry()
"""The thesis geometry: 600 mm side, b/a = 1.5."""

MIXING: FloatArray = np.array(
    [
        [1.0, -2.0, 0.0],  # Forward
        [1.0, 1.0, 1.0],  # Left
        [1.0, 1.0, -1.0],  # Right
    ]
)
"""Thesis table 1.3 for unit d: rows FCA (F, L, R), columns pilot input (COL, LON, LAT)."""
MIXING.flags.writeable = False

_CM = 0.01
BENCH_STEP_TESTS: dict[str, tuple[float, float, float]] = {
    "FWD_CYC": (2 * _CM, -1 * _CM, -1 * _CM),
    "AFT_CYC": (-2 * _CM, 1 * _CM, 1 * _CM),
    "LEFT_CYC": (0.0, 1 * _CM, -1 * _CM),
    "RIGHT_CYC": (0.0, -1 * _CM, 1 * _CM),
    "UP_COL": (-1 * _CM, -1 * _CM, -1 * _CM),
    "DOWN_COL": (1 * _CM, 1 * _CM, 1 * _CM),
}
"""Thesis table 3.7 bench step tests: FCA input-point displacements (x^F, x^L, x^R) [m].

Stored in F, L, R order (the thesis prints the columns F, R, L). With b/a = 1.5 each ±1 cm gives
∓15 mm of cylinder travel, e.g. FWD_CYC → (−30, +15, +15) mm.
"""


@dataclass(frozen=True)
class SwashplateAttitude:
    """Attitude of the stationary swashplate produced by the three FCA displacements."""

    pitch_rad: float | FloatArray
    """Pitch α [rad], positive for positive LON (forward FCA retracts, nose-down tilt)."""

    roll_rad: float | FloatArray
    """Roll β [rad], positive for positive LAT (right FCA retracts, left extends)."""

    heave_m: float | FloatArray
    """Heave λ [m]: vertical displacement of the plate centroid, the mean of the FCAs."""

    @property
    def pitch_deg(self) -> float | FloatArray:
        """Pitch α [deg]."""
        return _scalar(np.degrees(self.pitch_rad))

    @property
    def roll_deg(self) -> float | FloatArray:
        """Roll β [deg]."""
        return _scalar(np.degrees(self.roll_rad))


def _finite(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as a float array, rejecting NaN/inf with a message naming the input."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise BadInput(f"input {name}: must be finite, got {value!r}")
    return arr


def _per_fca(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as a finite float array with the three FCAs (F, L, R) on its first axis."""
    arr = _finite(name, value)
    if arr.ndim == 0 or arr.shape[0] != 3:
        raise BadInput(
            f"input {name}: first axis must hold the 3 FCAs (F, L, R), got shape {arr.shape}"
        )
    return arr


def pilot_to_fca_displacements(
    col: ArrayLike, lon: ArrayLike, lat: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> FloatArray:
    """FCA cylinder displacements D = MIXING @ (col, lon, lat) [m], shape (3, *broadcast).

    ``col``, ``lon``, ``lat`` are the "d" of thesis table 1.3 in metres of cylinder displacement.
    The mixing does not depend on ``geometry``; it is accepted for a uniform signature.
    """
    del geometry
    u = np.stack(np.broadcast_arrays(_finite("col", col), _finite("lon", lon), _finite("lat", lat)))
    return np.tensordot(MIXING, u, axes=1)


def fca_inputs_to_displacements(
    x_i: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> FloatArray:
    """Steady-state cylinder displacements D = −(b/a)·x_i [m] from the FCA input points."""
    return -geometry.lever_ratio_b_over_a * _per_fca("x_i", x_i)


def fca_displacements_to_inputs(
    displacements: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> FloatArray:
    """FCA input-point displacements x_i = −(a/b)·D [m] that hold the cylinders at D."""
    return -_per_fca("displacements", displacements) / geometry.lever_ratio_b_over_a


def pilot_to_fca_inputs(
    col: ArrayLike, lon: ArrayLike, lat: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> FloatArray:
    """FCA input-point displacements x_i [m] (shape (3, *broadcast)) for pilot inputs.

    x_i = −(a/b)·MIXING @ (col, lon, lat); units of the pilot inputs as in
    :func:`pilot_to_fca_displacements`.
    """
    return fca_displacements_to_inputs(pilot_to_fca_displacements(col, lon, lat), geometry)


def fca_displacements_to_pilot(
    displacements: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> tuple[float | FloatArray, float | FloatArray, float | FloatArray]:
    """Pilot inputs (col, lon, lat) [m of table-1.3 "d"] producing the FCA displacements D.

    Solves MIXING @ u = D (MIXING is invertible, det = −6); ``geometry`` is unused.
    """
    del geometry
    d = _per_fca("displacements", displacements)
    u = np.linalg.solve(MIXING, d.reshape(3, -1)).reshape(d.shape)
    return _scalar(u[0]), _scalar(u[1]), _scalar(u[2])


def _asin_checked(
    name: str, formula: str, arg: FloatArray, geometry: SwashplateGeometry
) -> FloatArray:
    """asin(arg), raising when |arg| > 1: displacements too large for the plate geometry."""
    worst = float(np.max(np.abs(arg)))
    if worst > 1.0:
        raise BadInput(
            f"{name}: asin argument {formula} reaches {worst:.6g} > 1 - FCA displacements are "
            f"impossible for side_length {geometry.side_length} m"
        )
    return np.arcsin(arg)


def swashplate_attitude(
    displacements: ArrayLike, geometry: SwashplateGeometry = DEFAULT_GEOMETRY
) -> SwashplateAttitude:
    """Pitch α, roll β and heave λ of the SSP from the FCA displacements D (F, L, R) [m].

    Uses the corrected thesis eqs. 2.137–2.138 (see the module docstring). ``displacements``
    has shape (3, ...); the attitude fields have the trailing shape (floats for shape (3,)).
    """
    d = _per_fca("displacements", displacements)
    d1, d2, d3 = d[0], d[1], d[2]
    pitch = _asin_checked(
        "pitch_rad", "((D2+D3)/2 - D1)/(3R/2)", ((d2 + d3) / 2 - d1) / geometry.height, geometry
    )
    roll = _asin_checked("roll_rad", "(D2 - D3)/s", (d2 - d3) / geometry.side_length, geometry)
    heave = (d1 + d2 + d3) / 3.0
    return SwashplateAttitude(
        pitch_rad=_scalar(pitch), roll_rad=_scalar(roll), heave_m=_scalar(heave)
    )
