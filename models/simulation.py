"""Time simulation of a :class:`~swashlab.models.system.SymbolicSystem` with CasADi's integrators.

Every input is ``u_k(t) = offset_k + amplitude_k·sin(2π·f_k·t)``: a step applied at t = 0 is an
offset, the thesis's bench tests are a pilot sine plus a static and a dynamic load. The signal
values and the plant parameters enter the integrator as parameters, so one compiled integrator
serves every scenario on the same time grid. The run starts from the equilibrium at
``u(0⁻) = initial_input`` (found with CasADi's Newton root finder), the way the bench tests
start from rest under the static load.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np

from .errors import BadInput
from .parameters import PlantParameters
from .runs import evaluate_into, output_map
from .system import SymbolicSystem

__all__ = ["InputSignal", "Simulation", "equilibrium", "null_state", "simulate"]


@dataclass(frozen=True)
class InputSignal:
    """``offset + amplitude·sin(2π·frequency_hz·t)`` in the input's SI unit."""

    offset: float = 0.0
    amplitude: float = 0.0
    frequency_hz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("offset", "amplitude", "frequency_hz"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise BadInput(f"input signal {name}: must be finite, got {value!r}")
        if self.frequency_hz < 0:
            raise BadInput(f"input signal frequency_hz: must be >= 0, got {self.frequency_hz}")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(2 * np.pi * self.frequency_hz * t)


@dataclass(frozen=True)
class Simulation:
    """Simulated trajectories: ``time`` (s), scaled states, and outputs in SI by name."""

    system_name: str
    time: np.ndarray
    states: np.ndarray  # (n_states, n_t), scaled
    outputs: Mapping[str, np.ndarray] = field(repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.outputs:
            raise KeyError(f"output {name!r}: unknown; have {', '.join(self.outputs)}")
        return self.outputs[name]


def _signal_vector(system: SymbolicSystem, signals: Mapping[str, InputSignal]) -> np.ndarray:
    unknown = sorted(set(signals) - set(system.input_names))
    if unknown:
        raise BadInput(f"input {unknown[0]}: unknown; expected one of {system.input_names}")
    rows = [signals.get(name, InputSignal()) for name in system.input_names]
    return np.array([[s.offset, s.amplitude, s.frequency_hz] for s in rows]).T.ravel()


@cache
def _integrator(system: SymbolicSystem, grid: tuple[float, ...], method: str) -> ca.Function:
    n_u = len(system.inputs)
    t = ca.SX.sym("t")
    signal = ca.SX.sym("signal", 3 * n_u)
    offset, amplitude, freq = signal[:n_u], signal[n_u : 2 * n_u], signal[2 * n_u :]
    u_t = offset + amplitude * ca.sin(2 * ca.pi * freq * t)
    f = ca.Function("f", [system.x, system.u, system.p], [system.rhs])
    x = ca.SX.sym("x", system.x.shape[0])
    p = ca.SX.sym("p", system.p.shape[0])
    dae = {"t": t, "x": x, "p": ca.vertcat(p, signal), "ode": f(x, u_t, p)}
    # BDF order 2 is A-stable; higher orders are step-limited by the lightly damped ~350 Hz
    # hydraulic mode (measured: 30 ms instead of 160 ms for the 30 s LOW_F run).
    opts = {"abstol": 1e-8, "reltol": 1e-6, "max_num_steps": 500000, "max_order": 2}
    return ca.integrator("sim", method, dae, grid[0], list(grid[1:]), opts)


@cache
def _equilibrium_solver(system: SymbolicSystem) -> ca.Function:
    x = ca.SX.sym("x", system.x.shape[0])
    up = ca.SX.sym("up", system.u.shape[0] + system.p.shape[0])
    u, p = up[: system.u.shape[0]], up[system.u.shape[0] :]
    f = ca.Function("f", [system.x, system.u, system.p], [system.rhs])
    residual = ca.Function("residual", [x, up], [f(x, u, p)])
    return ca.rootfinder("equilibrium", "newton", residual, {"abstol": 1e-12, "max_iter": 100})


def null_state(system: SymbolicSystem, params: PlantParameters) -> np.ndarray:
    """Scaled state at null: everything at rest, chamber pressures at (P_S + P_R)/2."""
    x0 = np.zeros(len(system.states))
    mean = 0.5 * (params.supply_pressure + params.tank_pressure)
    for i, s in enumerate(system.states):
        if s.name in ("P_A", "P_B"):
            x0[i] = mean / s.scale
    return x0


def equilibrium(
    system: SymbolicSystem, params: PlantParameters, inputs: Sequence[float] | None = None
) -> np.ndarray:
    """Scaled steady state for constant ``inputs`` (default zeros), by Newton from null."""
    u = np.zeros(len(system.inputs)) if inputs is None else np.asarray(inputs, float)
    solver = _equilibrium_solver(system)
    x = np.array(solver(null_state(system, params), np.r_[u, params.vector()])).ravel()
    f, _ = system.functions()
    residual = np.abs(np.array(f(x, u, params.vector()))).max()
    if not np.isfinite(residual) or residual > 1e-6:
        raise RuntimeError(f"{system.name}: no equilibrium found for inputs {u} ({residual=:.2g})")
    return x


def simulate(
    system: SymbolicSystem,
    params: PlantParameters,
    time: Sequence[float] | np.ndarray,
    inputs: Mapping[str, InputSignal],
    *,
    initial_input: Mapping[str, float] | None = None,
    method: str = "cvodes",
) -> Simulation:
    """Integrate ``system`` over ``time`` (s, increasing, starting at the initial state).

    Parameters
    ----------
    inputs:
        Signal of each input by name; inputs not named are zero.
    initial_input:
        Constant inputs before t = 0 that fix the initial equilibrium (default: all zero).
    method:
        CasADi integrator plugin, ``"cvodes"`` (BDF, default) or ``"idas"``.
    """
    grid = tuple(float(t) for t in time)
    if len(grid) < 2 or np.any(np.diff(grid) <= 0):
        raise BadInput("time: must be at least two strictly increasing values")
    u0 = np.zeros(len(system.inputs))
    for name, value in (initial_input or {}).items():
        u0[system.index("inputs", name)] = value
    x0 = equilibrium(system, params, u0)
    signal = _signal_vector(system, inputs)
    states_t = np.empty((len(grid), x0.size))  # (time, state): CasADi's column-major layout
    states_t[0] = x0
    p = np.asarray(params.vector(), float)
    evaluate_into(_integrator(system, grid, method), {0: x0, 2: np.r_[p, signal]}, states_t[1:])
    states = np.ascontiguousarray(states_t.T)
    t = np.array(grid)
    n_u = len(system.inputs)
    u = signal[:n_u, None] + signal[n_u : 2 * n_u, None] * np.sin(
        2 * np.pi * signal[2 * n_u :, None] * t
    )
    y_t = np.empty((t.size, len(system.outputs)))
    evaluate_into(output_map(system, t.size), {0: states_t, 1: u.T, 2: p}, y_t)
    y = np.ascontiguousarray(y_t.T)
    outputs = {name: y[i] for i, name in enumerate(system.output_names)}
    return Simulation(system.name, t, states, outputs)
