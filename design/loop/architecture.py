"""The controlled FCA: the plant's open loop wired to the chapter-4 control blocks in CasADi.

Block diagram (every block optional except the lever; signal names as in the model)::

    x_i ─► [prefilter] ─► x_i,f ──► lever (−b·x_i,f − a·x_fb)/(a+b) ──────────────┐
                            │                  ▲ x_fb = (x_p + f2/f1·x_fb,act)/(1 + f2/f1)
                            │                  └── feedback summer ◄── [feedback actuator] ◄── x_R
                            └► r = −(b/a)·x_i,f ─(+)─ e ─► SCA law ─(+)─► [servo] ─► x_SCA
                                          x_p ─(−)┘  − K_vR·v_R − K_pL·HP(P_L) ┘      │
    x_stab_cmd ─► [servo] ─► x_stab                                                        │
    x_v = K_ls·( lever + sca_linkage·x_SCA + stability_linkage·x_stab ) ◄──────────────────┘
          └─► plant (open loop: valve, cylinder, masses) ─► x_p, v_p, x_R, v_R, P_L, Q_L

The plant is :func:`swashlab.models.build` with ``loop="open"``; this module substitutes the
valve law for its spool input, so linear and nonlinear plants get the same controller. The
result is a :class:`~swashlab.models.SymbolicSystem` whose parameter vector is the plant's
datasheet followed by :class:`~swashlab.design.loop.controller.ControllerParameters`.

With ``break_at_valve=True`` the spool opening becomes the input ``x_v_break`` and the law's
output ``x_v_cmd`` an output: the loop broken at the valve, L(s) = −x_v_cmd/x_v_break, for gain
and phase margins.
"""

from __future__ import annotations

from functools import cache

import casadi as ca

from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import Signal, SymbolicSystem, build
from swashlab.models.errors import BadInput
from swashlab.models.parameters import PlantParameters
from swashlab.models.plants import PlantKind
from swashlab.models.units import POSITION_SCALE, PRESSURE_SCALE, VELOCITY_SCALE

__all__ = ["MECHANICAL_ONLY", "controlled_linear_model", "controlled_system"]

MECHANICAL_ONLY = ControllerStructure()
"""The original FCA: lever and layshaft, no electrical blocks."""


class _States:
    """Collects controller states (scaled) and their derivatives."""

    def __init__(self, sym) -> None:
        self.sym = sym
        self.signals: list[Signal] = []
        self.symbols: list = []
        self.rates: list = []

    def add(self, name: str, unit: str, description: str, scale: float):
        symbol = self.sym.sym(name)
        self.signals.append(Signal(name, unit, description, scale))
        self.symbols.append(symbol)
        self.rates.append(None)
        return symbol * scale, len(self.symbols) - 1

    def set_rate(self, index: int, rate_si) -> None:
        self.rates[index] = rate_si / self.signals[index].scale

    def servo(self, prefix: str, command, q) -> object:
        """Eq. 4.3 servo: 1/((s/w)² + 2·zeta·s/w + 1); returns its output (SI)."""
        y, iy = self.add(f"{prefix}", "m", f"{prefix} actuator displacement", POSITION_SCALE)
        v, iv = self.add(f"{prefix}_rate", "m/s", f"{prefix} actuator velocity", VELOCITY_SCALE)
        w, zeta = q["servo_natural_frequency"], q["servo_damping_ratio"]
        self.set_rate(iy, v)
        self.set_rate(iv, w**2 * (command - y) - 2 * zeta * w * v)
        return y


def _rotor_names(kind: PlantKind) -> tuple[str | None, str | None]:
    return {"1mass": (None, None), "2mass": ("x_R", "v_R"), "3mass": ("x_B", "v_B")}[kind]


@cache
def controlled_system(
    kind: PlantKind,
    structure: ControllerStructure = MECHANICAL_ONLY,
    *,
    hydraulics: str = "linear",
    break_at_valve: bool = False,
    sym=ca.SX,
) -> SymbolicSystem:
    """The plant ``kind`` under the mechanical lever and the control blocks of ``structure``."""
    plant = build(kind, loop="open", hydraulics=hydraulics, sym=sym)
    rotor_x, rotor_v = _rotor_names(kind)
    if rotor_x is None and (
        structure.feedback_actuator != "none" or structure.rotor_velocity_feedback
    ):
        raise BadInput(f"structure: {kind} has no rotor mass to feed back")
    n_plant = len(PlantParameters.names())
    q_sym = sym.sym("q", len(ControllerParameters.names()))
    q = {name: q_sym[i] for i, name in enumerate(ControllerParameters.names())}
    p_all = ca.vertcat(plant.p, q_sym)
    pp = {name: plant.p[i] for i, name in enumerate(PlantParameters.names())}

    inputs = [
        Signal("x_i", "m", "pilot input at the FCA input lever, + retracts (thesis sign)"),
        Signal("F_ext", "N", "external force on the outermost mass, + extends"),
    ]
    if structure.stability_input:
        inputs.append(Signal("x_stab_cmd", "m", "stability-actuator command (open loop)"))
    if break_at_valve:
        inputs.append(Signal("x_v_break", "m", "spool opening with the loop broken at the valve"))
    w = sym.sym("w", len(inputs))
    wn = {s.name: w[i] for i, s in enumerate(inputs)}

    states = _States(sym)
    xs = plant.x * ca.DM(plant.state_scales)
    named = {s.name: xs[i] for i, s in enumerate(plant.states)}
    if hydraulics == "nonlinear":
        named["P_L"] = named["P_A"] - named["P_B"]

    pilot = wn["x_i"]
    if structure.prefilter:
        xf, i_xf = states.add("x_i_f", "m", "prefiltered pilot input", POSITION_SCALE)
        vf, i_vf = states.add("x_i_f_rate", "m/s", "prefiltered pilot rate", VELOCITY_SCALE)
        wf = 2 * ca.pi * q["prefilter_frequency_hz"]
        states.set_rate(i_xf, vf)
        states.set_rate(i_vf, wf**2 * (pilot - xf) - 2 * q["prefilter_damping"] * wf * vf)
        pilot = xf

    extra_outputs: list[tuple[Signal, object]] = []
    feedback = named["x_p"]
    if structure.feedback_actuator != "none":
        x_rotor = named[rotor_x]
        if structure.feedback_actuator == "servo":
            x_rotor = states.servo("x_fbact", x_rotor, q)
        ratio = q["f2_f1"]
        feedback = (named["x_p"] + ratio * x_rotor) / (1 + ratio)
        extra_outputs.append((Signal("x_fbact", "m", "feedback-actuator displacement"), x_rotor))

    a, b = pp["lever_a"], pp["lever_b"]
    lever = (-b * pilot - a * feedback) / (a + b)
    valve_sum = lever

    if structure.has_sca_actuator:
        error = -(b / a) * pilot - named["x_p"]
        command = 0
        if structure.sca != "none":
            command = q["sca_kp"] * error
        if structure.sca in ("PI", "PID"):
            integral, i_int = states.add(
                "e_int", "m·s", "integral of the SCA position error", POSITION_SCALE
            )
            states.set_rate(i_int, error)
            command = command + q["sca_ki"] * integral
        if structure.sca == "PID":
            lag, i_lag = states.add(
                "e_lag", "m", "filtered SCA error (derivative term)", POSITION_SCALE
            )
            tau = q["derivative_filter_time"]
            states.set_rate(i_lag, (error - lag) / tau)
            command = command + q["sca_kd"] * (error - lag) / tau
        if structure.rotor_velocity_feedback:
            command = command - q["rotor_velocity_gain"] * named[rotor_v]
        if structure.pressure_feedback:
            low, i_low = states.add("P_L_low", "Pa", "low-passed load pressure", PRESSURE_SCALE)
            states.set_rate(i_low, (named["P_L"] - low) / q["pressure_filter_time"])
            command = command - q["pressure_feedback_gain"] * (named["P_L"] - low)
        x_sca = states.servo("x_SCA", command, q)
        valve_sum = valve_sum + q["sca_linkage_ratio"] * x_sca
        extra_outputs += [
            (Signal("x_SCA", "m", "SCA displacement"), x_sca),
            (Signal("u_SCA", "m", "SCA command"), command),
        ]
    if structure.stability_input:
        x_stab = states.servo("x_stab", wn["x_stab_cmd"], q)
        valve_sum = valve_sum + q["stability_linkage_ratio"] * x_stab
        extra_outputs.append((Signal("x_stab", "m", "stability-actuator displacement"), x_stab))

    valve_command = pp["layshaft_ratio"] * valve_sum
    spool = wn["x_v_break"] if break_at_valve else valve_command
    plant_inputs = ca.vertcat(spool, wn["F_ext"])
    plant_rhs = ca.substitute(plant.rhs, plant.u, plant_inputs)
    plant_y = ca.substitute(plant.y, plant.u, plant_inputs)
    if break_at_valve:
        extra_outputs.append(
            (Signal("x_v_cmd", "m", "valve law output (loop broken)"), valve_command)
        )

    x_all = ca.vertcat(plant.x, *states.symbols)
    rhs_all = ca.vertcat(plant_rhs, *states.rates)
    outputs = list(plant.outputs) + [s for s, _ in extra_outputs]
    y_all = ca.vertcat(plant_y, *[v for _, v in extra_outputs])
    tag = structure.key.replace("=", "_").replace(",", "_")
    return SymbolicSystem(
        name=f"fca_{kind}_{hydraulics}_{tag}{'_broken' if break_at_valve else ''}",
        states=(*plant.states, *states.signals),
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        x=x_all,
        u=w,
        p=p_all,
        rhs=rhs_all,
        y=y_all,
        parameter_names=(*PlantParameters.names()[:n_plant], *ControllerParameters.names()),
    )


@cache
def controlled_linear_model(
    kind: PlantKind,
    structure: ControllerStructure = MECHANICAL_ONLY,
    *,
    break_at_valve: bool = False,
):
    """The linear controlled FCA (cached): A, B, C, D symbolic in plant and controller values."""
    return controlled_system(kind, structure, break_at_valve=break_at_valve).linearize()
