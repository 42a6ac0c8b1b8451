"""Time runs of any :class:`SymbolicSystem` (the rig above all) that end in a result, not a crash.

Every input is a :class:`Waveform`: a sine plus the smooth step of thesis eq. 3.1. The run's
duration is a parameter of the compiled integrator (the ODE is integrated in normalised time
tau = t/T on a fixed grid of ``samples`` intervals), so one integrator serves every test of a
system whatever its length. The run starts from the equilibrium at u(0) found by Newton.

A run that cannot be done - no equilibrium, a chamber volume that is not positive within the
stroke, an integrator failure, non-finite states - is a :class:`Run` with ``ok=False`` and the
reason; callers report it like any other result.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np

from .errors import BadInput
from .system import SymbolicSystem

__all__ = [
    "DEFAULT_SAMPLES",
    "MAX_ORDER",
    "TOLERANCES",
    "Run",
    "Waveform",
    "bdf_max_order",
    "equilibrium",
    "evaluate_into",
    "output_map",
    "run",
    "start_state",
]

DEFAULT_SAMPLES = 2000
STEP_RATE = 24.0  # 1/s: thesis eq. 3.1
TOLERANCES = {"abstol": 1e-6, "reltol": 1e-4}
"""On the scaled states (cm, dm/s, 100 bar): abstol 1e-6 is 10 nm, 1e-7 m/s, 10 Pa. Measured
against abstol 1e-8/reltol 1e-6 (models.simulation's): the replayed bench sine tests move by at
most 0.003 dB and 0.007°, the 0.1 mm small-signal runs by 0.006 dB and 0.04°."""
MAX_ORDER = 2
"""BDF order limit of a run unless its caller knows better (:func:`bdf_max_order`)."""
BDF_STABILITY_DEG = {3: 86.03, 4: 73.35, 5: 51.83}
"""A(α) of BDF orders 3-5 (Hairer & Wanner II, V.2; rounded down): stable for every step on
the modes within α of the negative real axis; orders 1 and 2 are A-stable."""
ORDER_MARGIN_DEG = 0.5
"""Margin [deg] between a mode and the wedge: the nonlinear run moves the linear modes (the
design's load equilibrium turns its 258 rad/s mode by 0.3°)."""


def bdf_max_order(eigenvalues: np.ndarray) -> int:
    """Highest BDF order (2..5) whose A(α) wedge holds every stable mode with the margin.

    A lightly damped mode outside the wedge caps the step of that order (the order is then
    slower, not less accurate: the error test still holds). Measured at the tolerances of
    :data:`TOLERANCES`: the bench FCAs' 246/568 rad/s modes sit at 85.7-86.1° and the 30 s
    LOW_F run takes 1.8x the time at order 3; the main study's best design (modes within 84.9°,
    its pressure feedback damps them) takes 26-51 % less time on its saturated runs at order 3.
    """
    lam = np.asarray(eigenvalues, complex)
    lam = lam[lam.real < 0]
    widest = float(np.degrees(np.arctan2(np.abs(lam.imag), -lam.real)).max()) if lam.size else 0
    order = 2
    for k, alpha in BDF_STABILITY_DEG.items():
        if widest + ORDER_MARGIN_DEG <= alpha:
            order = k
    return order


@dataclass(frozen=True)
class Waveform:
    """``offset + amplitude·sin(2π·f·t) + step·(tanh(rate·(t − step_time)) + 1)/2`` (SI).

    The step is thesis eq. 3.1 with its parenthesis restored (as printed, tanh(24(t − t_d) + 1)/2
    would run from −A/2 to +A/2); ``step_rate`` 24 1/s is the thesis's.
    """

    offset: float = 0.0
    amplitude: float = 0.0
    frequency_hz: float = 0.0
    step: float = 0.0
    step_time: float = 0.0
    step_rate: float = STEP_RATE

    def __post_init__(self) -> None:
        for name in ("offset", "amplitude", "frequency_hz", "step", "step_time", "step_rate"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise BadInput(f"waveform {name}: must be finite, got {value!r}")
        if self.frequency_hz < 0 or self.step_rate <= 0:
            raise BadInput("waveform: frequency_hz must be >= 0 and step_rate > 0")

    def row(self) -> list[float]:
        return [
            self.offset,
            self.amplitude,
            self.frequency_hz,
            self.step,
            self.step_time,
            self.step_rate,
        ]

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return _waveform_value(np, np.asarray(t, float), self.row())


def _waveform_value(lib, t, row):
    offset, amplitude, freq, step, t_step, rate = (row[i] for i in range(6))
    sine = amplitude * lib.sin(2 * np.pi * freq * t)
    return offset + sine + step * (lib.tanh(rate * (t - t_step)) + 1.0) / 2.0


@dataclass(frozen=True)
class Run:
    """A time run: ``time`` [s] and named outputs [SI], or ``ok=False`` with its ``reason``."""

    system_name: str
    ok: bool
    reason: str = ""
    time: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    outputs: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)
    inputs: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.outputs:
            raise KeyError(f"output {name!r}: unknown; have {', '.join(self.outputs)}")
        return self.outputs[name]


@cache
def _integrator(system: SymbolicSystem, samples: int, max_order: int = MAX_ORDER) -> ca.Function:
    n_u = len(system.inputs)
    tau = ca.SX.sym("tau")
    duration = ca.SX.sym("T")
    rows = ca.SX.sym("w", 6, n_u)
    u_t = ca.vertcat(*[_waveform_value(ca, tau * duration, rows[:, k]) for k in range(n_u)])
    f = ca.Function("f", [system.x, system.u, system.p], [system.rhs])
    x = ca.SX.sym("x", system.x.shape[0])
    p = ca.SX.sym("p", system.p.shape[0])
    dae = {
        "t": tau,
        "x": x,
        "p": ca.vertcat(p, ca.vec(rows), duration),
        "ode": duration * f(x, u_t, p),
    }
    grid = list(np.linspace(0.0, 1.0, samples + 1)[1:])
    # BDF order <= 2 by default, as models.simulation; at these tolerances the 30 s LOW_F run
    # of the 3-mass FCA takes 4.8x fewer right-hand-side evaluations than models.simulation's
    # (orders above 2 take more steps there: see bdf_max_order).
    opts = {**TOLERANCES, "max_num_steps": 2_000_000, "max_order": max_order}
    return ca.integrator(f"run_{system.name}", "cvodes", dae, 0.0, grid, opts)


@cache
def output_map(system: SymbolicSystem, points: int) -> ca.Function:
    """``h`` on ``points`` samples: (states, inputs) per column, one parameter vector."""
    _, h = system.functions()
    return h.map(f"{h.name()}_map{points}", "serial", points, [2], [])  # one p for all points


def evaluate_into(fn: ca.Function, args: Mapping[int, np.ndarray], result: np.ndarray) -> None:
    """``fn``'s first output into ``result`` through a zero-copy buffer (no DM conversions).

    CasADi stores matrices column-major: an (n, N) argument or result is an (N, n) C-ordered
    numpy array. Converting the 3001-sample trajectories to and from ``DM`` took 20-40 % of a
    run. Raises RuntimeError as ``fn(...)`` would (an integrator failure).
    """
    if not (result.flags.c_contiguous and result.dtype == np.float64):
        raise ValueError("evaluate_into: result must be a C-contiguous float64 array")
    buffer, trigger = fn.buffer()
    held = []  # the buffers point into these arrays until ``trigger`` returns
    for index, value in args.items():
        array = np.ascontiguousarray(value, dtype=float)
        held.append(array)
        buffer.set_arg(index, memoryview(array))
    buffer.set_res(0, memoryview(result))
    trigger()


@cache
def _equilibrium_solver(system: SymbolicSystem) -> ca.Function:
    n_u = system.u.shape[0]
    x = ca.SX.sym("x", system.x.shape[0])
    up = ca.SX.sym("up", n_u + system.p.shape[0])
    f = ca.Function("f", [system.x, system.u, system.p], [system.rhs])
    residual = ca.Function("residual", [x, up], [f(x, up[:n_u], up[n_u:])])
    opts = {"abstol": 1e-12, "max_iter": 100, "error_on_fail": False}
    return ca.rootfinder("equilibrium", "newton", residual, opts)


def start_state(
    system: SymbolicSystem, p: Sequence[float], supply_pressure: float, tank_pressure: float
) -> np.ndarray:
    """Newton's starting guess: at rest, chambers at the mean pressure, P_S at its set point."""
    x0 = np.zeros(len(system.states))
    for i, s in enumerate(system.states):
        name = s.name.rsplit(".", 1)[-1]
        if name in ("P_A", "P_B"):
            x0[i] = 0.5 * (supply_pressure + tank_pressure) / s.scale
        elif name == "P_S":
            x0[i] = supply_pressure / s.scale
    return x0


def _newton(system: SymbolicSystem, p, u, guess) -> tuple[np.ndarray, float]:
    solver = _equilibrium_solver(system)
    x = np.array(solver(guess, np.r_[np.asarray(u, float), np.asarray(p, float)])).ravel()
    f, _ = system.functions()
    residual = float(np.abs(np.array(f(x, u, p))).max()) if np.all(np.isfinite(x)) else math.inf
    return x, residual


def equilibrium(
    system: SymbolicSystem, p: Sequence[float], u: Sequence[float], guess: np.ndarray
) -> tuple[np.ndarray | None, str]:
    """Scaled steady state for constant inputs ``u``, or (None, reason).

    Newton from ``guess``; when that fails (a large static load on a soft rotor spring moves the
    rotor far from rest), Newton along the inputs scaled by 1/8, 2/8, ..., 1 (continuation).
    The same question asked again (the sine tests of one rig all start at rest) is answered
    from the last few answers, a copy of the same numbers.
    """
    key = (
        system,
        *(np.ascontiguousarray(v, float).tobytes() for v in (p, u, guess)),
    )
    with _EQUILIBRIA_LOCK:
        known = _EQUILIBRIA.get(key)
    if known is None:
        known = _solve_equilibrium(system, p, u, guess)
        with _EQUILIBRIA_LOCK:
            while len(_EQUILIBRIA) >= 64:
                _EQUILIBRIA.pop(next(iter(_EQUILIBRIA)))
            _EQUILIBRIA[key] = known
    x, reason = known
    return (None if x is None else x.copy()), reason


_EQUILIBRIA: dict[tuple, tuple[np.ndarray | None, str]] = {}
_EQUILIBRIA_LOCK = threading.Lock()


def _solve_equilibrium(system: SymbolicSystem, p, u, guess) -> tuple[np.ndarray | None, str]:
    u = np.asarray(u, float)
    x, residual = _newton(system, p, u, guess)
    if not (math.isfinite(residual) and residual <= 1e-6):
        x = np.asarray(guess, float)
        for scale in np.linspace(0.125, 1.0, 8):
            x, residual = _newton(system, p, scale * u, x)
            if not (math.isfinite(residual) and residual <= 1e-6):
                break
    if not (math.isfinite(residual) and residual <= 1e-6):
        return None, f"no equilibrium at the initial inputs (residual {residual:.2g})"
    return x, ""


def run(
    system: SymbolicSystem,
    p: Sequence[float],
    duration_s: float,
    waveforms: Mapping[str, Waveform],
    *,
    guess: np.ndarray,
    samples: int = DEFAULT_SAMPLES,
    max_order: int = MAX_ORDER,
) -> Run:
    """Integrate ``system`` for ``duration_s`` from the equilibrium at u(0).

    ``p`` is the full parameter vector (``system.parameter_names``); inputs not named in
    ``waveforms`` are zero; ``guess`` seeds the equilibrium search (see :func:`start_state`);
    ``max_order`` caps the BDF order (:func:`bdf_max_order`).
    """
    unknown = sorted(set(waveforms) - set(system.input_names))
    if unknown:
        raise BadInput(f"input {unknown[0]}: unknown; expected one of {system.input_names}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise BadInput(f"duration: must be > 0 s, got {duration_s!r}")
    if max_order not in (1, 2, 3, 4, 5):
        raise BadInput(f"max_order: must be 1..5, got {max_order!r}")
    rows = np.array(
        [waveforms.get(name, Waveform()).row() for name in system.input_names], float
    ).T  # (6, n_u)
    u0 = np.array([waveforms.get(n, Waveform())(np.array(0.0)) for n in system.input_names])
    x0, reason = equilibrium(system, p, u0, guess)
    if x0 is None:
        return Run(system.name, False, reason)
    states_t = np.empty((samples + 1, x0.size))  # (time, state): column-major (state, time)
    states_t[0] = x0
    try:
        evaluate_into(
            _integrator(system, samples, max_order),
            {0: x0, 2: np.r_[np.asarray(p, float), rows.T.ravel(), duration_s]},
            states_t[1:],
        )
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        return Run(system.name, False, f"integrator failed: {first[:200]}")
    if not np.all(np.isfinite(states_t)):
        return Run(system.name, False, "integrator returned non-finite states (blow-up)")
    t = np.linspace(0.0, duration_s, samples + 1)
    u = np.array([waveforms.get(n, Waveform())(t) for n in system.input_names])
    y_t = np.empty((t.size, len(system.outputs)))
    evaluate_into(output_map(system, t.size), {0: states_t, 1: u.T, 2: p}, y_t)
    y = np.ascontiguousarray(y_t.T)
    outputs = {name: y[i] for i, name in enumerate(system.output_names)}
    inputs = {name: u[i] for i, name in enumerate(system.input_names)}
    return Run(system.name, True, "", t, outputs, inputs)
