"""Plant factories: the 1-, 2- and 3-mass FCA-rotor models, linear and nonlinear.

One flight control actuator drives a chain of masses (thesis 2.2, 2.3, appendix B)::

      x_i ──► lever a,b ──► K_ls ──►(+)──► x_v ──► valve ──► Q_L ──► cylinder A_P ──► F_h
                 ▲                  ▲ x_v_aux (SCA / stability actuator, at the spool)     │
                 └──────────── x_p ◄┴────────────────────────────────────────────────────┘
      piston M_P ──K_S,B_S── swashplate M_S ──K_B,B_B── blades M_B ◄── F_ext     (3-mass)
      piston M_P ──K_R,B_R── rotor M_R ◄── F_ext                                  (2-mass)
      M_1 = M_P + M_R, load spring K_1 to ground ◄── F_ext                        (1-mass)

Sign convention (thesis 2.2.4, table 3.7): x_p > 0 extends the cylinder, x_v > 0 opens P->A,
and the pilot input x_i is positive in the direction that *retracts* the cylinder, so that the
lever gives x_v = K_ls·(−b·x_i − a·x_p)/(a + b) and the steady state x_p/x_i = −b/a = −1.5.
External forces are positive in the +x_p direction (a 5 kN opposing load is F_ext = −5 kN).

The linear models are written in Merritt's form (:mod:`.hydraulics`); the nonlinear model has
both chamber pressures, orifice flows, stroke-dependent volumes, Coulomb friction, spool-opening
limits and end stops. Both share the mass chain and the lever, so the only difference between
them is the hydraulics, and a test checks that the Jacobian of the nonlinear model at null
equals the linear model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Literal

import casadi as ca

from . import hydraulics as hyd
from .errors import BadInput
from .linear import LinearModel
from .system import ParameterSymbols, Signal, Sym, SymbolicSystem, parameter_symbols
from .units import POSITION_SCALE, PRESSURE_SCALE, VELOCITY_SCALE

__all__ = [
    "KINDS",
    "PlantKind",
    "build",
    "linear_model",
    "nonlinear_model",
    "position_outputs",
    "rotor_output",
]

PlantKind = Literal["1mass", "2mass", "3mass"]
Loop = Literal["open", "closed"]
KINDS: tuple[PlantKind, ...] = ("1mass", "2mass", "3mass")

COULOMB_VELOCITY = 1e-3  # m/s: tanh smoothing of Coulomb friction


def rotor_output(kind: PlantKind) -> str:
    """The output the rotor's motion is read on: ``x_R``, or the piston's ``x_p`` for the
    1-mass model (it has no rotor mass)."""
    return "x_p" if kind == "1mass" else "x_R"


def position_outputs(kind: PlantKind) -> tuple[str, ...]:
    """The position outputs of a controlled plant: ``x_p``, and ``x_R`` where there is a rotor."""
    return ("x_p",) if kind == "1mass" else ("x_p", "x_R")


@dataclass(frozen=True)
class _Body:
    name: str  # suffix of x_/v_ signals
    description: str
    mass: Callable[[ParameterSymbols], ca.SX]


@dataclass(frozen=True)
class _Link:
    stiffness: Callable[[ParameterSymbols], ca.SX]
    damping: Callable[[ParameterSymbols], ca.SX]


def _bodies(kind: PlantKind) -> tuple[tuple[_Body, ...], tuple[_Link, ...]]:
    if kind == "1mass":
        return (_Body("p", "piston and load (1-mass)", lambda p: p.one_mass_total_mass),), ()
    if kind == "2mass":
        return (
            _Body("p", "piston", lambda p: p.piston_mass),
            _Body("R", "rotor equivalent mass", lambda p: p.rotor_mass),
        ), (_Link(lambda p: p.rotor_stiffness, lambda p: p.rotor_damping),)
    if kind == "3mass":
        return (
            _Body("p", "piston", lambda p: p.piston_mass),
            _Body("S", "swashplate", lambda p: p.swashplate_mass),
            _Body("B", "blades", lambda p: p.blade_mass),
        ), (
            _Link(lambda p: p.swashplate_stiffness, lambda p: p.swashplate_damping),
            _Link(lambda p: p.blade_stiffness, lambda p: p.blade_damping),
        )
    raise BadInput(f"model kind: unknown {kind!r}; expected one of {', '.join(KINDS)}")


def _chain_accelerations(
    kind: PlantKind,
    p: ParameterSymbols,
    pos: list,
    vel: list,
    piston_force: ca.SX,
    external_force: ca.SX,
) -> list:
    """Newton's law for the mass chain [m/s²]; piston_force acts on the first body."""
    bodies, links = _bodies(kind)
    forces = [piston_force - p.piston_viscous_friction * vel[0]] + [0.0] * (len(bodies) - 1)
    if kind == "1mass":
        forces[0] = (
            piston_force - p.one_mass_load_stiffness * pos[0] - p.one_mass_load_damping * vel[0]
        )
    for i, link in enumerate(links):
        tension = link.stiffness(p) * (pos[i] - pos[i + 1]) + link.damping(p) * (
            vel[i] - vel[i + 1]
        )
        forces[i] = forces[i] - tension
        forces[i + 1] = forces[i + 1] + tension
    forces[-1] = forces[-1] + external_force
    return [f / body.mass(p) for f, body in zip(forces, bodies, strict=True)]


def _mechanical_signals(kind: PlantKind) -> list[Signal]:
    bodies, _ = _bodies(kind)
    signals: list[Signal] = []
    for body in bodies:
        signals.append(
            Signal(f"x_{body.name}", "m", f"displacement of the {body.description}", POSITION_SCALE)
        )
        signals.append(
            Signal(f"v_{body.name}", "m/s", f"velocity of the {body.description}", VELOCITY_SCALE)
        )
    return signals


def _inputs(loop: Loop) -> tuple[Signal, ...]:
    force = Signal("F_ext", "N", "external force on the outermost mass, + extends")
    if loop == "open":
        return (Signal("x_v", "m", "main control valve spool opening, + opens P->A"), force)
    return (
        Signal("x_i", "m", "pilot input at the FCA input lever, + retracts (thesis sign)"),
        force,
        Signal("x_v_aux", "m", "extra spool opening from electrical actuators (SCA, stability)"),
    )


def _spool_opening(loop: Loop, p: ParameterSymbols, u, x_feedback) -> ca.SX:
    """Commanded spool opening [m]: the input itself, or the lever and layshaft law."""
    if loop == "open":
        return u[0]
    a, b = p.lever_a, p.lever_b
    return p.layshaft_ratio * (-b * u[0] - a * x_feedback) / (a + b) + u[2]


def _rotor_output_signals(kind: PlantKind) -> list[tuple[Signal, str]]:
    """(output signal, state it reads) pairs beyond x_p, including the x_R alias."""
    if kind == "2mass":
        return [(Signal("x_R", "m", "rotor equivalent displacement"), "x_R")]
    if kind == "3mass":
        return [
            (Signal("x_S", "m", "swashplate displacement"), "x_S"),
            (Signal("x_B", "m", "blade equivalent displacement"), "x_B"),
            (
                Signal("x_R", "m", "rotor displacement (= blade x_B, the rotor side of the LVDT)"),
                "x_B",
            ),
        ]
    return []


def build(
    kind: PlantKind,
    *,
    loop: Loop = "closed",
    hydraulics: Literal["linear", "nonlinear"] = "linear",
    sym: Sym = ca.SX,
) -> SymbolicSystem:
    """Build a plant as a :class:`SymbolicSystem`, symbolic in every parameter.

    Parameters
    ----------
    kind:
        ``"1mass"``, ``"2mass"`` or ``"3mass"``.
    loop:
        ``"open"``: the valve opening x_v is the input; ``"closed"``: the mechanical feedback
        lever and layshaft close the loop and x_i, F_ext, x_v_aux are the inputs.
    hydraulics:
        ``"linear"``: Merritt's linearisation at null (state P_L); ``"nonlinear"``: both chamber
        pressures (states P_A, P_B) with orifice flows, limits and friction (thesis 2.5).
    sym:
        ``casadi.SX`` (default, fast) or ``casadi.MX``.
    """
    _bodies(kind)
    if loop not in ("open", "closed"):
        raise BadInput(f"loop: unknown {loop!r}; expected 'open' or 'closed'")
    builder = {"linear": _linear_hydraulics, "nonlinear": _nonlinear_hydraulics}.get(hydraulics)
    if builder is None:
        raise BadInput(f"hydraulics: unknown {hydraulics!r}; expected 'linear' or 'nonlinear'")
    mech = _mechanical_signals(kind)
    pressure_signals, hydraulic = builder()
    states = (*mech, *pressure_signals)
    inputs = _inputs(loop)
    p = parameter_symbols(sym)
    x = sym.sym("x", len(states))
    u = sym.sym("u", len(inputs))
    scales = ca.DM([s.scale for s in states])
    xs = x * scales  # SI values
    n_mech = len(mech)
    pos = [xs[i] for i in range(0, n_mech, 2)]
    vel = [xs[i] for i in range(1, n_mech, 2)]
    x_v_cmd = _spool_opening(loop, p, u, pos[0])
    hydraulic_force, pressure_rates, hyd_outputs = hydraulic(
        p, xs[n_mech:], pos[0], vel[0], x_v_cmd
    )
    acc = _chain_accelerations(kind, p, pos, vel, hydraulic_force, u[1])
    rates = []
    for v, a in zip(vel, acc, strict=True):
        rates += [v, a]
    rhs = ca.vertcat(*rates, *pressure_rates) / scales

    named = {s.name: xs[i] for i, s in enumerate(states)}
    outputs: list[Signal] = [
        Signal("x_p", "m", "cylinder (piston) displacement"),
        Signal("v_p", "m/s", "cylinder velocity"),
    ]
    values = [named["x_p"], named["v_p"]]
    for signal, source in _rotor_output_signals(kind):
        outputs.append(signal)
        values.append(named[source])
    for signal, value in hyd_outputs:
        outputs.append(signal)
        values.append(value)
    return SymbolicSystem(
        name=f"fca_{kind}_{loop}_{hydraulics}",
        states=states,
        inputs=inputs,
        outputs=tuple(outputs),
        x=x,
        u=u,
        p=p.vector,
        rhs=rhs,
        y=ca.vertcat(*values),
    )


def _linear_hydraulics():
    signals = [Signal("P_L", "Pa", "load pressure P_A − P_B", PRESSURE_SCALE)]

    def hydraulic(p, pressures, x_p, v_p, x_v):
        p_load = pressures[0]
        kq = hyd.flow_gain(p)
        kc = hyd.flow_pressure_coefficient(p)
        q_load = kq * x_v - kc * p_load
        compliance = 2.0 * p.chamber_volume / (4.0 * p.bulk_modulus)  # V_t/(4 beta)
        dp_load = (q_load - p.piston_area * v_p - p.internal_leakage * p_load) / compliance
        outputs = [
            (Signal("P_L", "Pa", "load pressure P_A − P_B"), p_load),
            (Signal("x_v", "m", "spool opening"), x_v),
            (Signal("Q_L", "m³/s", "load flow (Merritt), magnitude = pump flow drawn"), q_load),
        ]
        return p.piston_area * p_load, [dp_load], outputs

    return signals, hydraulic


def _nonlinear_hydraulics():
    signals = [
        Signal("P_A", "Pa", "pressure of chamber A (extends), absolute", PRESSURE_SCALE),
        Signal("P_B", "Pa", "pressure of chamber B (retracts), absolute", PRESSURE_SCALE),
    ]

    def hydraulic(p, pressures, x_p, v_p, x_v_cmd):
        p_a, p_b = pressures[0], pressures[1]
        limit = p.valve_max_opening
        x_v = ca.fmin(ca.fmax(x_v_cmd, -limit), limit)
        x0 = p.valve_null_opening
        pos_edge = x0 + hyd.edge_opening(x_v)
        neg_edge = x0 + hyd.edge_opening(-x_v)
        ps, pr = p.supply_pressure, p.tank_pressure

        def flow(opening, dp):
            return hyd.orifice_flow(
                opening, dp, p.discharge_coefficient, p.valve_area_gradient, p.fluid_density
            )

        q_supply_a = flow(pos_edge, ps - p_a)
        q_a_tank = flow(neg_edge, p_a - pr)
        q_supply_b = flow(neg_edge, ps - p_b)
        q_b_tank = flow(pos_edge, p_b - pr)
        q_a = q_supply_a - q_a_tank  # into A
        q_b = q_supply_b - q_b_tank  # into B
        leak = p.internal_leakage * (p_a - p_b)  # A -> B
        area = p.piston_area
        volume_a = p.chamber_volume + area * x_p
        volume_b = p.chamber_volume - area * x_p
        dp_a = p.bulk_modulus / volume_a * (q_a - area * v_p - leak)
        dp_b = p.bulk_modulus / volume_b * (q_b + area * v_p + leak)
        stroke = p.piston_half_stroke
        end_stop = -p.end_stop_stiffness * (
            ca.fmax(x_p - stroke, 0.0) - ca.fmax(-x_p - stroke, 0.0)
        )
        coulomb = -p.piston_coulomb_friction * ca.tanh(v_p / COULOMB_VELOCITY)
        force = area * (p_a - p_b) + end_stop + coulomb
        outputs = [
            (Signal("P_L", "Pa", "load pressure P_A − P_B"), p_a - p_b),
            (Signal("x_v", "m", "spool opening (after the opening limit)"), x_v),
            (Signal("Q_L", "m³/s", "load flow (Q_A − Q_B)/2"), 0.5 * (q_a - q_b)),
            (Signal("P_A", "Pa", "chamber A pressure, absolute"), p_a),
            (Signal("P_B", "Pa", "chamber B pressure, absolute"), p_b),
            (Signal("Q_S", "m³/s", "flow drawn from the supply"), q_supply_a + q_supply_b),
        ]
        return force, [dp_a, dp_b], outputs

    return signals, hydraulic


@cache
def linear_model(kind: PlantKind, loop: Loop = "closed") -> LinearModel:
    """The linear model of ``kind`` (cached), A, B, C, D symbolic in the parameters."""
    return build(kind, loop=loop, hydraulics="linear").linearize()


@cache
def nonlinear_model(kind: PlantKind = "3mass", loop: Loop = "closed") -> SymbolicSystem:
    """The nonlinear model of ``kind`` (cached)."""
    return build(kind, loop=loop, hydraulics="nonlinear")
