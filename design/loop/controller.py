"""The thesis's chapter-4 control hardware and gains: structure and parameters.

A :class:`ControllerStructure` says which blocks exist (it fixes the state dimension); the
:class:`ControllerParameters` give their values and are symbolic in the closed-loop model, so
optimisers differentiate with respect to every gain. Both read like a datasheet.

Linkage normalisation: thesis 4.17 sums the electrical actuators into the valve through linkage
ratios c, d, e, f (x_v,1 = ce/((c+d)(e+f))·x_stab + de/((c+d)(e+f))·x_pilot + f/(e+f)·x_SCA)
before the layshaft. swashlab divides by the mechanical path's ratio de/((c+d)(e+f)), so that
``layshaft_ratio`` keeps its meaning (the mechanical loop gain, as in the original FCA; the
thesis "reconsiders" the layshaft for exactly this reason, 4.3) and the electrical paths enter
with the ratios f(c+d)/(de) (SCA) and c/d (stability actuator): 2 and 1 for c = d, e = f.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from swashlab.models.errors import BadInput
from swashlab.models.parameters import ParameterSet

__all__ = [
    "DESIGN_ALIASES",
    "FEEDBACK_ACTUATORS",
    "SCA_LAWS",
    "ControllerParameters",
    "ControllerStructure",
    "controller_parameter_info",
]

DESIGN_ALIASES = {
    "K_ls": "layshaft_ratio",
    "K_P": "sca_kp",
    "K_I": "sca_ki",
    "K_D": "sca_kd",
    "f2_f1": "f2_f1",
    "K_vR": "rotor_velocity_gain",
    "K_pL": "pressure_feedback_gain",
}
"""Short design-variable names (the thesis's symbols) -> parameter names."""

ScaLaw = Literal["none", "P", "PI", "PID"]
FeedbackActuator = Literal["none", "servo", "ideal"]
SCA_LAWS: tuple[str, ...] = get_args(ScaLaw)
"""The SCA control laws a structure may name."""
FEEDBACK_ACTUATORS: tuple[str, ...] = get_args(FeedbackActuator)
"""The rotor-feedback actuators a structure may name."""


@dataclass(frozen=True)
class ControllerStructure:
    """Which control blocks are installed; each adds its states to the closed loop."""

    sca: ScaLaw = "none"
    """Swashplate Control Actuator law on the LVDT position error (thesis 4.4.1)."""
    feedback_actuator: FeedbackActuator = "none"
    """Rotor-position feedback into the feedback summer (thesis 4.4.2): through the servo
    transfer function of eq. 4.3, ideal (x_fb,act = x_R), or absent (f2/f1 has no effect)."""
    stability_input: bool = False
    """Open-loop stability-actuator input ``x_stab_cmd`` through the servo (thesis 4.2)."""
    rotor_velocity_feedback: bool = False
    """Rotor velocity into the SCA command (thesis 5.2's suggestion; not in the thesis)."""
    pressure_feedback: bool = False
    """High-passed load pressure into the SCA command (classic hydraulic damping loop)."""
    prefilter: bool = False
    """Second-order shaping filter on the pilot command."""

    def __post_init__(self) -> None:
        if self.sca not in SCA_LAWS:
            raise BadInput(f"structure sca: unknown {self.sca!r}; expected none, P, PI or PID")
        if self.feedback_actuator not in FEEDBACK_ACTUATORS:
            raise BadInput(
                f"structure feedback_actuator: unknown {self.feedback_actuator!r}; "
                "expected none, servo or ideal"
            )
        for name in (
            "stability_input",
            "rotor_velocity_feedback",
            "pressure_feedback",
            "prefilter",
        ):
            if not isinstance(getattr(self, name), bool):
                raise BadInput(f"structure {name}: must be true or false")

    @property
    def has_sca_actuator(self) -> bool:
        """The SCA servo exists when any electrical law drives it."""
        return self.sca != "none" or self.rotor_velocity_feedback or self.pressure_feedback

    @property
    def key(self) -> str:
        """A short text naming the structure (``sca=PI,fb=servo``...), for records and keys."""
        parts = [f"sca={self.sca}", f"fb={self.feedback_actuator}"]
        parts += [
            n
            for n in (
                "stability_input",
                "rotor_velocity_feedback",
                "pressure_feedback",
                "prefilter",
            )
            if getattr(self, n)
        ]
        return ",".join(parts)


def _c(unit: str, meaning: str, source: str, *, sign: str = "any") -> Any:
    return field(metadata={"unit": unit, "meaning": meaning, "source": source, "sign": sign})


@dataclass(frozen=True)
class ControllerParameters(ParameterSet):
    """Values of the control blocks (SI units). Unused blocks ignore their values."""

    UNKNOWN = "unknown controller parameter name"

    sca_kp: float = _c("m/m", "SCA proportional gain K_P on the position error", "design")
    sca_ki: float = _c("1/s", "SCA integral gain K_I", "design")
    sca_kd: float = _c("s", "SCA derivative gain K_D", "design")
    f2_f1: float = _c(
        "-", "feedback-summer ratio f2/f1 (rotor : piston), eq. 4.19", "design", sign="nonneg"
    )
    rotor_velocity_gain: float = _c("m/(m/s)", "rotor velocity into the SCA command", "design")
    pressure_feedback_gain: float = _c("m/Pa", "high-passed P_L into the SCA command", "design")
    pressure_filter_time: float = _c(
        "s", "time constant of the pressure high-pass", "assumed: 0.05 s", sign="positive"
    )
    prefilter_frequency_hz: float = _c(
        "Hz", "natural frequency of the pilot prefilter", "design", sign="positive"
    )
    prefilter_damping: float = _c(
        "-", "damping ratio of the pilot prefilter", "design", sign="positive"
    )
    servo_natural_frequency: float = _c(
        "rad/s",
        "servo-actuator natural frequency, eq. 4.3",
        "thesis 4.2: 340 rad/s",
        sign="positive",
    )
    servo_damping_ratio: float = _c(
        "-",
        "servo-actuator damping ratio, eq. 4.3",
        "thesis 4.2 as printed: 14/340 s gives 7 (0.7 is the likely intent, erratum 10)",
        sign="positive",
    )
    sca_linkage_ratio: float = _c(
        "-",
        "SCA path relative to the mechanical path, f(c+d)/(de)",
        "thesis 4.3: c = d, e = f gives 2",
        sign="positive",
    )
    stability_linkage_ratio: float = _c(
        "-",
        "stability-actuator path relative to the mechanical path, c/d",
        "thesis 4.3: c = d gives 1",
        sign="positive",
    )
    derivative_filter_time: float = _c(
        "s", "first-order filter on the SCA derivative term", "assumed: 1 ms", sign="positive"
    )

    def __post_init__(self) -> None:
        for info in controller_parameter_info():
            value = getattr(self, info["name"])
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise BadInput(f"parameter {info['name']}: must be a number, got {value!r}")
            if not math.isfinite(value):
                raise BadInput(f"parameter {info['name']}: must be finite, got {value!r}")
            if info["sign"] == "positive" and value <= 0:
                raise BadInput(f"parameter {info['name']}: must be > 0, got {value!r}")
            if info["sign"] == "nonneg" and value < 0:
                raise BadInput(f"parameter {info['name']}: must be >= 0, got {value!r}")

    @classmethod
    def default(cls, **overrides: float) -> ControllerParameters:
        """Zero gains, the thesis's literal servo (340 rad/s, ζ = 7) and linkages."""
        values = {
            "sca_kp": 0.0,
            "sca_ki": 0.0,
            "sca_kd": 0.0,
            "f2_f1": 0.0,
            "rotor_velocity_gain": 0.0,
            "pressure_feedback_gain": 0.0,
            "pressure_filter_time": 0.05,
            "prefilter_frequency_hz": 20.0,
            "prefilter_damping": 0.7,
            "servo_natural_frequency": 340.0,
            "servo_damping_ratio": 7.0,
            "sca_linkage_ratio": 2.0,
            "stability_linkage_ratio": 1.0,
            "derivative_filter_time": 1e-3,
        }
        cls.check_names(overrides)
        values.update({k: float(v) for k, v in overrides.items()})
        return cls(**values)


def controller_parameter_info() -> tuple[dict[str, str], ...]:
    """Datasheet lines (name, unit, meaning, source, sign) of :class:`ControllerParameters`."""
    return tuple({"name": f.name, **f.metadata} for f in dataclasses.fields(ControllerParameters))
