"""The plant's parameter set, read like a datasheet.

Every field carries its SI unit, what it means and where its value comes from: a thesis section
("thesis"), a value derived from a thesis figure or number ("derived"), or an assumed typical value
with the reason ("assumed"). The default set :func:`thesis` reproduces the thesis's figures
(91 Hz hydraulic mode of the 1-mass FCA, 2.4 Hz rotor mode, x_p/x_i = -1.5) on a physically
consistent model; ``docs/parameters.md`` explains each choice.

>>> p = thesis()
>>> round(p.hydraulic_natural_frequency_hz(p.one_mass_total_mass), 1)
91.0
>>> try:
...     p.replace(rotor_mass=-1.0)
... except ValueError as error:  # a BadInput
...     print(error)
parameter rotor_mass: must be > 0 kg, got -1.0
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

from .errors import BadInput
from .units import L_PER_MIN_TO_M3_PER_S

__all__ = [
    "ParameterInfo",
    "ParameterSet",
    "PlantParameters",
    "nonnegative",
    "parameter_info",
    "parse_assignments",
    "positive",
    "suggest",
    "thesis",
]


class ParameterSet:
    """Base of the frozen dataclasses of float parameters (plant, rig, controller): their names
    in declaration order (the layout of the models' parameter vector) and validated copies."""

    UNKNOWN: ClassVar[str] = "unknown parameter name"
    """What an unknown name is told: ``parameter NAME: <UNKNOWN>``."""
    EXCEEDS: ClassVar[tuple[tuple[str, str], ...]] = ()
    """Pairs ``(high, low)`` of same-unit parameters: ``high`` must be larger than ``low``."""

    def __post_init__(self) -> None:
        """:class:`BadInput` naming the first field that is no finite number of its datasheet
        sign (:func:`positive`, :func:`nonnegative`), then the first broken :attr:`EXCEEDS`."""
        for info in self.info():
            value = getattr(self, info.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise BadInput(f"parameter {info.name}: must be a number, got {value!r}")
            if not math.isfinite(value):
                raise BadInput(f"parameter {info.name}: must be finite, got {value!r}")
            if info.positive and value <= 0:
                raise BadInput(f"parameter {info.name}: must be > 0 {info.unit}, got {value!r}")
            if info.nonneg and value < 0:
                raise BadInput(f"parameter {info.name}: must be >= 0 {info.unit}, got {value!r}")
        for high, low in self.EXCEEDS:
            if getattr(self, high) <= getattr(self, low):
                unit = next(info.unit for info in self.info() if info.name == low)
                raise BadInput(
                    f"parameter {high}: must exceed {low} ({getattr(self, low)} {unit}), "
                    f"got {getattr(self, high)}"
                )

    @classmethod
    @functools.cache
    def info(cls) -> tuple[ParameterInfo, ...]:
        """The datasheet lines of the fields (declared by :func:`positive`, :func:`nonnegative`)."""
        return tuple(ParameterInfo(f.name, **f.metadata) for f in dataclasses.fields(cls))

    @classmethod
    def from_values(cls, values: Mapping[str, float], overrides: Mapping[str, float]) -> Self:
        """The set of ``values`` with ``overrides`` (validated names, floats) applied."""
        cls.check_names(overrides)
        return cls(**{**values, **{k: float(v) for k, v in overrides.items()}})

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """All parameter names, in declaration (datasheet) order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def check_names(cls, names: Iterable[str]) -> None:
        """:class:`BadInput` naming the first (sorted) of ``names`` that is not a parameter."""
        unknown = sorted(set(names) - set(cls.names()))
        if unknown:
            raise BadInput(
                f"parameter {unknown[0]}: {cls.UNKNOWN}{suggest(unknown[0], cls.names())}"
            )

    def replace(self, **changes: float) -> Self:
        """A copy with some values changed; an unknown name is an error naming it."""
        self.check_names(changes)
        return dataclasses.replace(self, **{k: float(v) for k, v in changes.items()})

    def as_dict(self) -> dict[str, float]:
        """Name -> value, in :meth:`names` order."""
        return {name: getattr(self, name) for name in self.names()}

    def vector(self) -> list[float]:
        """Values in :meth:`names` order, the layout of the models' symbolic parameter vector."""
        return [getattr(self, name) for name in self.names()]


def suggest(name: str, candidates: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the closest of ``candidates`` to a mistyped name, or nothing."""
    close = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def _datasheet_field(unit: str, meaning: str, source: str, positive: bool) -> Any:
    return field(
        metadata={
            "unit": unit,
            "meaning": meaning,
            "source": source,
            "positive": positive,
            "nonneg": not positive,
        }
    )


def positive(unit: str, meaning: str, source: str) -> Any:
    """A dataclass field whose value must be > 0, with its datasheet line in the metadata."""
    return _datasheet_field(unit, meaning, source, positive=True)


def nonnegative(unit: str, meaning: str, source: str) -> Any:
    """A dataclass field whose value must be >= 0, with its datasheet line in the metadata."""
    return _datasheet_field(unit, meaning, source, positive=False)


@dataclass(frozen=True)
class ParameterInfo:
    """One datasheet line: name, unit, meaning, source and the sign it must have."""

    name: str
    unit: str
    meaning: str
    source: str
    positive: bool
    nonneg: bool


@dataclass(frozen=True)
class PlantParameters(ParameterSet):
    """Physical parameters of one flight control actuator and its rotor load (SI units).

    Build it with :func:`thesis` and change it with :meth:`replace`; both validate every value.
    """

    # --- supply and fluid -------------------------------------------------------------------
    supply_pressure: float = positive(
        "Pa",
        "supply pressure P_S (absolute)",
        "thesis 1.1.2: 20.7 MPa",
    )
    tank_pressure: float = positive(
        "Pa",
        "return (tank) pressure P_R (absolute)",
        "assumed: vented reservoir, 0.1 MPa",
    )
    bulk_modulus: float = positive(
        "Pa",
        "effective bulk modulus beta",
        "thesis table 3.2 (MIL-H-87257)",
    )
    fluid_density: float = positive(
        "kg/m³",
        "fluid density rho",
        "assumed: MIL-H-87257 class fluid",
    )
    pump_flow: float = positive(
        "m³/s",
        "pump flow capacity of the whole rig (3 FCAs)",
        "thesis table 3.5: 59.2 L/min",
    )
    fca_count: float = positive(
        "-",
        "FCAs sharing the pump",
        "thesis 1.1.3: three FCAs at 120°",
    )

    # --- main control valve -----------------------------------------------------------------
    discharge_coefficient: float = positive(
        "-",
        "orifice discharge coefficient C_d",
        "assumed: sharp-edged spool orifice",
    )
    valve_area_gradient: float = positive(
        "m",
        "orifice area per spool displacement (slot width w)",
        "assumed: 5 mm slot",
    )
    valve_null_opening: float = nonnegative(
        "m",
        "equivalent null-leakage opening x_0 of each of the four metering edges",
        "assumed: 1 µm, about 0.06 L/min null leakage (thesis 2.5.2.1: slight underlap)",
    )
    valve_max_opening: float = positive(
        "m",
        "maximum spool opening |x_v|",
        "assumed: 1 mm (thesis 2.2.1 linearises at 1e-3 m)",
    )

    # --- cylinder ---------------------------------------------------------------------------
    piston_area: float = positive(
        "m²",
        "effective piston area A_P (balanced)",
        "thesis 2.4.1",
    )
    chamber_volume: float = positive(
        "m³",
        "volume of each chamber at mid stroke incl. lines",
        "thesis 2.4.1: A_P x 0.1 m",
    )
    internal_leakage: float = nonnegative(
        "m³/(s·Pa)",
        "cross-piston leakage coefficient C_ip = 1/R",
        "thesis 2.4.2, eq. 2.133 corrected: R = 1.88e13 Pa·s/m³",
    )
    piston_half_stroke: float = positive(
        "m",
        "piston travel from mid stroke to an end stop",
        "assumed: ±40 mm (ELA stroke 80 mm)",
    )
    piston_viscous_friction: float = nonnegative(
        "N·s/m",
        "viscous friction B_P of the piston seals (2-/3-mass)",
        "derived: damping ratio 0.1 of the piston's own hydraulic mode (as B_1)",
    )
    piston_coulomb_friction: float = nonnegative(
        "N",
        "Coulomb friction of the piston seals (nonlinear model only)",
        "thesis 5.2: the thesis model has none; set it to study seal friction",
    )

    # --- mechanical feedback ----------------------------------------------------------------
    lever_a: float = positive(
        "-",
        "feedback-lever arm a (cylinder side)",
        "thesis 3.1.4: b/a = 1.5",
    )
    lever_b: float = positive(
        "-",
        "feedback-lever arm b (pilot side)",
        "thesis 3.1.4: b/a = 1.5",
    )
    layshaft_ratio: float = positive(
        "-",
        "layshaft reduction K_ls",
        "derived: K_v = 2π·0.217 Hz / tan(1.96°), the LOW_F bench phase lag (thesis 3.1.4.2.1)",
    )

    # --- masses, springs, dampers -----------------------------------------------------------
    one_mass_total_mass: float = positive(
        "kg",
        "moving mass M_1 of the 1-mass model",
        "derived: 91 Hz mode, thesis 2.2.3",
    )
    one_mass_load_stiffness: float = nonnegative(
        "N/m",
        "load spring K_1 of the 1-mass model",
        "assumed 0: the bench load actuator is force controlled (thesis 3.1.1)",
    )
    one_mass_load_damping: float = nonnegative(
        "N·s/m",
        "load damper B_1 to ground of the 1-mass model (thesis 2.2.2)",
        "derived: hydraulic-mode damping ratio 0.1 assumed (Merritt: 0.1-0.2 measured)",
    )
    piston_mass: float = positive(
        "kg",
        "piston-rod mass M_P",
        "assumed: M_P + M_R = M_1",
    )
    rotor_mass: float = positive(
        "kg",
        "rotor equivalent mass M_R (2-mass)",
        "assumed: M_P + M_R = M_1",
    )
    rotor_stiffness: float = positive(
        "N/m",
        "rotor equivalent stiffness K_R",
        "derived: 2.4 Hz rotor mode, thesis 4.4.2",
    )
    rotor_damping: float = nonnegative(
        "N·s/m",
        "rotor equivalent damping B_R",
        "derived: damping ratio 0.15 assumed",
    )
    swashplate_mass: float = positive(
        "kg",
        "swashplate equivalent mass M_S (3-mass)",
        "assumed",
    )
    swashplate_stiffness: float = positive(
        "N/m",
        "piston-swashplate stiffness K_S",
        "derived: 40 Hz swashplate mode (assumed)",
    )
    swashplate_damping: float = nonnegative(
        "N·s/m",
        "piston-swashplate damping B_S",
        "derived: damping ratio 0.05",
    )
    blade_mass: float = positive(
        "kg",
        "blade equivalent mass M_B (3-mass)",
        "assumed: M_S + M_B = M_R",
    )
    blade_stiffness: float = positive(
        "N/m",
        "swashplate-blade stiffness K_B",
        "derived: 2.4 Hz blade mode, thesis 4.4.2",
    )
    blade_damping: float = nonnegative(
        "N·s/m",
        "swashplate-blade damping B_B",
        "derived: damping ratio 0.15",
    )
    end_stop_stiffness: float = positive(
        "N/m",
        "stiffness of the cylinder end stops (nonlinear model)",
        "assumed: steel stop",
    )

    EXCEEDS = (("supply_pressure", "tank_pressure"),)
    """The valves meter flow by the drop from P_S to P_R (Merritt 5.3), so P_S must exceed P_R."""

    def __iter__(self) -> Iterator[tuple[str, float]]:
        return iter(self.as_dict().items())

    # --- derived quantities -----------------------------------------------------------------
    @property
    def flow_gain(self) -> float:
        """Valve flow gain K_q = C_d·w·sqrt((P_S - P_R)/rho) at null [m²/s] (Merritt 5.3)."""
        return (
            self.discharge_coefficient
            * self.valve_area_gradient
            * math.sqrt((self.supply_pressure - self.tank_pressure) / self.fluid_density)
        )

    @property
    def valve_flow_capacity(self) -> float:
        """Most flow the open valve can pass [m³/s]: full opening, whole P_S − P_R drop.

        The end of Merritt's flow-pressure parabola (P_L = −(P_S − P_R)): sqrt(2)·K_q·x_v,max.
        """
        return math.sqrt(2.0) * self.flow_gain * self.valve_max_opening

    @property
    def pump_flow_per_fca(self) -> float:
        """Pump flow share of one FCA [m³/s]."""
        return self.pump_flow / self.fca_count

    @property
    def velocity_gain(self) -> float:
        """Mechanical-loop velocity gain K_v = K_ls·K_q·a/((a+b)·A_P) [1/s]."""
        a, b = self.lever_a, self.lever_b
        return self.layshaft_ratio * self.flow_gain * a / ((a + b) * self.piston_area)

    def hydraulic_natural_frequency_hz(self, mass: float) -> float:
        """Merritt's sqrt(4·beta·A_P²/(V_t·M)) for a centred balanced cylinder [Hz]."""
        total_volume = 2.0 * self.chamber_volume
        omega = math.sqrt(4.0 * self.bulk_modulus * self.piston_area**2 / (total_volume * mass))
        return omega / (2.0 * math.pi)


def parameter_info() -> tuple[ParameterInfo, ...]:
    """The datasheet lines of :class:`PlantParameters`, in field order."""
    return PlantParameters.info()


# Figures the default set is derived from (thesis numbers, cited at their use).
HYDRAULIC_MODE_HZ = 91.0  # thesis 2.2.3, fig. 2.5
LOW_F_TEST = (0.217, 1.96)  # Hz, phase lag in degrees: thesis 3.1.4.2.1 bench test
ROTOR_MODE_HZ = 2.4  # thesis 4.4.2: "approximately at 2.3 Hz"; 2.5 Hz in 4.4.3
SWASHPLATE_MODE_HZ = 40.0  # assumed: well above the blade mode (thesis 3.1.5.1)
ROTOR_DAMPING_RATIO = 0.15  # assumed
SWASHPLATE_DAMPING_RATIO = 0.05  # assumed
HYDRAULIC_DAMPING_RATIO = 0.1  # assumed: Merritt 6.2 reports 0.1-0.2 measured on servos


def _spring_for(mass: float, frequency_hz: float) -> float:
    return mass * (2.0 * math.pi * frequency_hz) ** 2


def _damper_for(mass: float, stiffness: float, ratio: float) -> float:
    return 2.0 * ratio * math.sqrt(stiffness * mass)


def thesis(**overrides: float) -> PlantParameters:
    """The default parameter set, derived from the thesis figures; keyword overrides allowed.

    Derived values are recomputed from the figures they come from *before* the overrides apply,
    so an override changes one value only.
    """
    piston_area = 7e-4
    chamber_volume = piston_area * 0.1
    bulk_modulus = 1.379e9
    # 91 Hz hydraulic mode of the 1-mass FCA -> its moving mass (Merritt).
    omega_h = 2.0 * math.pi * HYDRAULIC_MODE_HZ
    one_mass = 4.0 * bulk_modulus * piston_area**2 / (2.0 * chamber_volume * omega_h**2)
    piston_mass = 4.0
    hydraulic_stiffness = 4.0 * bulk_modulus * piston_area**2 / (2.0 * chamber_volume)  # N/m
    rotor_mass = one_mass - piston_mass
    rotor_stiffness = _spring_for(rotor_mass, ROTOR_MODE_HZ)
    swashplate_mass = 15.0
    blade_mass = rotor_mass - swashplate_mass
    swashplate_stiffness = _spring_for(swashplate_mass, SWASHPLATE_MODE_HZ)
    blade_stiffness = _spring_for(blade_mass, ROTOR_MODE_HZ)
    lever_a, lever_b = 1.0, 1.5
    supply, tank, density, cd, width = 20.7e6, 0.1e6, 850.0, 0.61, 5e-3
    # Velocity gain from the lowest bench frequency, where any unmodelled lag matters least:
    # a first-order loop lags by atan(omega/K_v).
    velocity_gain = 2.0 * math.pi * LOW_F_TEST[0] / math.tan(math.radians(LOW_F_TEST[1]))
    flow_gain = cd * width * math.sqrt((supply - tank) / density)
    layshaft = velocity_gain * piston_area * (lever_a + lever_b) / (lever_a * flow_gain)
    values: dict[str, float] = {
        "supply_pressure": supply,
        "tank_pressure": tank,
        "bulk_modulus": bulk_modulus,
        "fluid_density": density,
        "pump_flow": 59.2 * L_PER_MIN_TO_M3_PER_S,
        "fca_count": 3.0,
        "discharge_coefficient": cd,
        "valve_area_gradient": width,
        "valve_null_opening": 1e-6,
        "valve_max_opening": 1e-3,
        "piston_area": piston_area,
        "chamber_volume": chamber_volume,
        "internal_leakage": 1.0 / 1.88e13,
        "piston_half_stroke": 0.04,
        "piston_viscous_friction": _damper_for(
            piston_mass, hydraulic_stiffness, HYDRAULIC_DAMPING_RATIO
        ),
        "piston_coulomb_friction": 0.0,
        "lever_a": lever_a,
        "lever_b": lever_b,
        "layshaft_ratio": layshaft,
        "one_mass_total_mass": one_mass,
        "one_mass_load_stiffness": 0.0,
        "one_mass_load_damping": _damper_for(
            one_mass, hydraulic_stiffness, HYDRAULIC_DAMPING_RATIO
        ),
        "piston_mass": piston_mass,
        "rotor_mass": rotor_mass,
        "rotor_stiffness": rotor_stiffness,
        "rotor_damping": _damper_for(rotor_mass, rotor_stiffness, ROTOR_DAMPING_RATIO),
        "swashplate_mass": swashplate_mass,
        "swashplate_stiffness": swashplate_stiffness,
        "swashplate_damping": _damper_for(
            swashplate_mass, swashplate_stiffness, SWASHPLATE_DAMPING_RATIO
        ),
        "blade_mass": blade_mass,
        "blade_stiffness": blade_stiffness,
        "blade_damping": _damper_for(blade_mass, blade_stiffness, ROTOR_DAMPING_RATIO),
        "end_stop_stiffness": 1e8,
    }
    return PlantParameters.from_values(values, overrides)


def parse_assignments(items: Mapping[str, str] | list[str]) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings (CLI ``--param``) into overrides; errors name the item."""
    pairs = items.items() if isinstance(items, Mapping) else (_split(item) for item in items)
    out: dict[str, float] = {}
    known = set(PlantParameters.names())
    for name, text in pairs:
        if name not in known:
            raise BadInput(f"parameter {name}: unknown parameter name{suggest(name, known)}")
        try:
            value = float(text)
        except ValueError:
            raise BadInput(f"parameter {name}: {text!r} is not a number") from None
        out[name] = value
    return out


def _split(item: str) -> tuple[str, str]:
    name, sep, text = item.partition("=")
    if not sep or not name.strip():
        raise BadInput(f"parameter {item!r}: expected NAME=VALUE")
    return name.strip(), text.strip()
