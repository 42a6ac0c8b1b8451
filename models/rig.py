"""The thesis's test rig as one nonlinear model: three FCAs at 120° sharing one pump.

Each FCA is any nonlinear single-FCA :class:`~swashlab.models.system.SymbolicSystem` whose
plant parameter ``supply_pressure`` feeds its orifices and whose output ``Q_S`` is the flow it
draws from the supply (:func:`~swashlab.models.plants.build` with ``hydraulics="nonlinear"``,
open or closed loop, with or without controller blocks). The rig gives each FCA its own states
and inputs (prefixed ``F.``, ``L.``, ``R.``: Forward, Left, Right, the order of
:mod:`.kinematics`), its own load-actuator force (its ``F_ext`` input), and replaces the
constant supply pressure by one shared state ``P_S``::

    (V_s / beta)·dP_S/dt = Q_pump(P_S) − Σ_k Q_S,k

The pump is pressure compensated (thesis 3.1.2.4, table 3.5): it delivers what the rig draws
while P_S sits on its regulation line from 21.2 MPa at zero flow to 20.1 MPa at its full
59.2 L/min, and no more, so when the FCAs together ask for more the supply pressure sags below
20.1 MPa. Above 21.2 MPa the line continues to negative flow (the compensator and relief
valve take back what the FCAs push into the supply).

Chamber pressures are bounded below: a chamber pressure at the cavitation floor cannot fall
further (its rate is cut to >= 0 within a 10 kPa band), and the simulation flags cavitation when
a chamber reaches the floor. Valve opening limit and end stops are those of the FCA model.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

from .errors import BadInput
from .parameters import ParameterInfo, ParameterSet, positive
from .system import Signal, SymbolicSystem
from .units import PRESSURE_SCALE

__all__ = [
    "FCA_NAMES",
    "RigParameters",
    "build_rig",
    "rig_parameter_info",
]

FCA_NAMES = ("F", "L", "R")
"""Forward, Left, Right FCA: the order of :mod:`.kinematics` (thesis 1.1.3)."""

CAVITATION_BAND = 1e4  # Pa: width of the smooth floor on the chamber pressure rates


@dataclass(frozen=True)
class RigParameters(ParameterSet):
    """Parameters of the rig around the FCAs (SI units), read like a datasheet.

    The pump's flow capacity is :attr:`PlantParameters.pump_flow` (table 3.5, 59.2 L/min); the
    values here are what the rig adds to the single-FCA datasheet.
    """

    UNKNOWN = "unknown rig parameter name"
    EXCEEDS = (("pump_zero_flow_pressure", "pump_full_flow_pressure"),)
    """The compensator's regulation line falls from zero to full flow (thesis table 3.5)."""

    pump_zero_flow_pressure: float = positive(
        "Pa",
        "pump outlet pressure at zero flow (regulator set point)",
        "thesis table 3.5",
    )
    pump_full_flow_pressure: float = positive(
        "Pa",
        "pump outlet pressure at full flow (end of the regulation line)",
        "thesis table 3.5",
    )
    supply_volume: float = positive(
        "m³",
        "oil volume of the pressure line between pump and FCAs (hoses, filter, manifold)",
        "assumed: 0.5 L; the thesis names no accumulator (3.1.2, table 3.1)",
    )
    cavitation_pressure: float = positive(
        "Pa",
        "absolute chamber pressure floor (vapour and air release)",
        "assumed: 10 kPa absolute, typical for mineral hydraulic oil",
    )

    @classmethod
    def thesis(cls, **overrides: float) -> RigParameters:
        """The default rig: table 3.5 pump, 0.5 L supply line, 10 kPa cavitation floor."""
        values = {
            "pump_zero_flow_pressure": 21.2e6,
            "pump_full_flow_pressure": 20.1e6,
            "supply_volume": 0.5e-3,
            "cavitation_pressure": 1e4,
        }
        return cls.from_values(values, overrides)

    def pump_flow_at(self, supply_pressure: float, pump_flow: float) -> float:
        """Pump delivery [m³/s] at ``supply_pressure`` on the regulation line (numeric)."""
        span = self.pump_zero_flow_pressure - self.pump_full_flow_pressure
        return pump_flow * min((self.pump_zero_flow_pressure - supply_pressure) / span, 1.0)


def rig_parameter_info() -> tuple[ParameterInfo, ...]:
    """The datasheet lines of :class:`RigParameters`, in field order."""
    return RigParameters.info()


def _pump_flow(supply_pressure, q_max, rig: dict[str, ca.SX]):
    span = rig["pump_zero_flow_pressure"] - rig["pump_full_flow_pressure"]
    return q_max * ca.fmin((rig["pump_zero_flow_pressure"] - supply_pressure) / span, 1.0)


def _floored(rate, pressure, floor):
    """``rate``, but not negative where ``pressure`` has reached ``floor`` (smooth gate)."""
    gate = 0.5 * (1.0 + ca.tanh((floor + CAVITATION_BAND - pressure) / CAVITATION_BAND))
    return rate + ca.fmax(-rate, 0.0) * gate


def build_rig(fca: SymbolicSystem, fca_names: Sequence[str] = FCA_NAMES) -> SymbolicSystem:
    """The rig of ``len(fca_names)`` copies of ``fca`` on one pump (see the module docstring).

    The parameter vector is ``fca.parameter_names`` followed by :meth:`RigParameters.names`;
    the FCA's ``supply_pressure`` value is ignored (the state ``P_S`` replaces it).
    """
    names = list(fca.parameter_names)
    for required in ("supply_pressure", "pump_flow", "bulk_modulus"):
        if required not in names:
            raise BadInput(f"{fca.name}: parameter {required!r} missing; not an FCA model")
    if "Q_S" not in fca.output_names:
        raise BadInput(f"{fca.name}: no output Q_S; the rig needs the nonlinear hydraulics")
    sym = type(fca.x)
    p_fca = sym.sym("p_fca", len(names))
    p_rig = sym.sym("p_rig", len(RigParameters.names()))
    rig = {n: p_rig[i] for i, n in enumerate(RigParameters.names())}
    supply_scaled = sym.sym("P_S")
    supply = supply_scaled * PRESSURE_SCALE
    p_local = ca.vertcat(
        *[supply if n == "supply_pressure" else p_fca[i] for i, n in enumerate(names)]
    )
    floor = rig["cavitation_pressure"]
    pressure_rows = [i for i, s in enumerate(fca.states) if s.name in ("P_A", "P_B")]

    states: list[Signal] = []
    inputs: list[Signal] = []
    outputs: list[Signal] = []
    xs, us, rhs, ys = [], [], [], []
    demand = 0
    for tag in fca_names:
        x = sym.sym(f"x_{tag}", fca.x.shape[0])
        u = sym.sym(f"u_{tag}", fca.u.shape[0])
        rate = ca.substitute([fca.rhs], [fca.x, fca.u, fca.p], [x, u, p_local])[0]
        y = ca.substitute([fca.y], [fca.x, fca.u, fca.p], [x, u, p_local])[0]
        rows = [rate[i] for i in range(rate.shape[0])]
        for i in pressure_rows:
            scale = fca.states[i].scale
            rows[i] = _floored(rows[i] * scale, x[i] * scale, floor) / scale
        xs.append(x)
        us.append(u)
        rhs.append(ca.vertcat(*rows))
        ys.append(y)
        demand = demand + y[fca.index("outputs", "Q_S")]
        states += [dataclasses.replace(s, name=f"{tag}.{s.name}") for s in fca.states]
        inputs += [dataclasses.replace(s, name=f"{tag}.{s.name}") for s in fca.inputs]
        outputs += [dataclasses.replace(s, name=f"{tag}.{s.name}") for s in fca.outputs]
    beta = p_fca[names.index("bulk_modulus")]
    q_pump = _pump_flow(supply, p_fca[names.index("pump_flow")], rig)
    supply_rate = beta / rig["supply_volume"] * (q_pump - demand)
    supply_signal = Signal("P_S", "Pa", "supply pressure at the FCA inlets, absolute")
    states.append(dataclasses.replace(supply_signal, scale=PRESSURE_SCALE))
    outputs += [
        supply_signal,
        Signal("Q_pump", "m³/s", "pump delivery"),
        Signal("Q_demand", "m³/s", "flow the FCAs draw from the supply"),
    ]
    return SymbolicSystem(
        name=f"rig{len(fca_names)}_{fca.name}",
        states=tuple(states),
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        x=ca.vertcat(*xs, supply_scaled),
        u=ca.vertcat(*us),
        p=ca.vertcat(p_fca, p_rig),
        rhs=ca.vertcat(*rhs, supply_rate / PRESSURE_SCALE),
        y=ca.vertcat(*ys, supply, q_pump, demand),
        parameter_names=(*names, *RigParameters.names()),
    )
