"""Model additions the physical model lacks, each physically placed and named.

Outside the FCA loop (they change no closed-loop stability, only what the bench sees):

- ``delay``: a pure delay τ of the pilot path or the logging, exp(−jωτ) — exact in the
  frequency domain;
- ``pilot_lag``: a first-order lag 1/(1 + jωT) of the pilot-input actuator (PIA, thesis
  3.1.2.3: "command of PIA is processed with [its] transfer function");
- ``pilot_lag2``: a second-order PIA lag ω_n²/(ω_n² − ω² + 2jζω_nω);
- ``measurement_lag``: a first-order lag of the position measurement (indistinguishable from
  ``pilot_lag`` on output/input Bode points: same transfer function, other place);
- ``measurement_gain``: a calibration gain g of the displacement measurement.

Inside the loop (it does change stability):

- ``valve_lag``: a first-order lag of the spool, x_v = x_v,cmd/(1 + jωT_v).

Every addition has its parameters with unit, default bounds and start value. The frequency
responses are written with real arithmetic (CasADi has no complex numbers) so that IPOPT gets
exact derivatives. Their time-domain forms (the delay as a [2/2] Padé approximant) are in
:mod:`.time_domain`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from swashlab.models.errors import BadInput

__all__ = ["ADDITIONS", "Addition", "FreeParameter", "out_of_loop_response"]


@dataclass(frozen=True)
class FreeParameter:
    """A fitted parameter: name, unit, bounds (SI), start value, log scaling and its meaning."""

    name: str
    unit: str
    low: float
    high: float
    initial: float
    log: bool
    meaning: str = ""

    @property
    def scale(self) -> float:
        """Scale of a linearly fitted parameter (θ = value/scale is of order one)."""
        return max(abs(self.low), abs(self.high)) or 1.0

    def to_theta(self, value: float) -> float:
        return float(np.log(value)) if self.log else value / self.scale

    def from_theta(self, theta: float) -> float:
        return float(np.exp(np.clip(theta, -700.0, 700.0))) if self.log else theta * self.scale

    def theta_bounds(self) -> tuple[float, float]:
        return self.to_theta(self.low), self.to_theta(self.high)


@dataclass(frozen=True)
class Addition:
    """A named addition: where it sits, whether it is inside the FCA loop, its parameters."""

    name: str
    placement: str
    """Where the element sits, as the report and the identification record print it."""
    in_loop: bool
    """Inside the FCA loop: built into the loop, it changes the closed loop and its stability;
    outside, its response multiplies the loop's (adds in dB and degrees)."""
    parameters: tuple[FreeParameter, ...]


_PLACEMENTS = (  # addition, where it sits, inside the FCA loop
    ("delay", "pilot path or logging (outside the loop)", False),
    ("pilot_lag", "pilot-input actuator, first order (outside the loop)", False),
    ("pilot_lag2", "pilot-input actuator, second order (outside the loop)", False),
    ("measurement_lag", "position measurement, first order (outside the loop)", False),
    ("measurement_gain", "position measurement calibration (outside the loop)", False),
    ("valve_lag", "main control valve spool, first order (inside the loop)", True),
)
_PARAMETERS = (  # addition: parameter, unit, default bounds, start value, log scaling, meaning
    ("delay", "delay_s", "s", 0.0, 0.05, 0.005, False, "pure delay τ"),
    ("pilot_lag", "pilot_lag_s", "s", 0.0, 0.05, 0.005, False, "PIA time constant"),
    ("pilot_lag2", "pilot_frequency_hz", "Hz", 2.0, 200.0, 20.0, True, "PIA natural frequency"),
    ("pilot_lag2", "pilot_damping", "-", 0.1, 3.0, 0.7, True, "PIA damping ratio"),
    ("measurement_lag", "measurement_lag_s", "s", 0.0, 0.05, 0.005, False, "sensor time constant"),
    ("measurement_gain", "measurement_gain", "-", 0.8, 1.2, 1.0, False, "sensor gain error"),
    ("valve_lag", "valve_lag_s", "s", 0.0, 0.05, 0.005, False, "spool time constant"),
)
ADDITIONS: dict[str, Addition] = {
    name: Addition(
        name,
        placement,
        in_loop,
        tuple(FreeParameter(*row[1:]) for row in _PARAMETERS if row[0] == name),
    )
    for name, placement, in_loop in _PLACEMENTS
}


def out_of_loop_response(name: str, omega: ca.SX, values: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
    """(amplitude [dB], phase lag [deg]) an outside-the-loop addition adds at ω [rad/s]."""
    deg = 180.0 / ca.pi
    if name == "delay":
        return ca.SX(0.0), omega * values["delay_s"] * deg
    if name in ("pilot_lag", "measurement_lag"):
        wt = omega * values[f"{name}_s"]
        return -10.0 * ca.log10(1.0 + wt**2), ca.atan(wt) * deg
    if name == "pilot_lag2":
        r = omega / (2.0 * ca.pi * values["pilot_frequency_hz"])
        zeta = values["pilot_damping"]
        re, im = 1.0 - r**2, 2.0 * zeta * r
        return -10.0 * ca.log10(re**2 + im**2), ca.atan2(im, re) * deg
    if name == "measurement_gain":
        return 20.0 * ca.log10(values["measurement_gain"]), ca.SX(0.0)
    raise BadInput(f"addition {name!r}: not an outside-the-loop addition")
