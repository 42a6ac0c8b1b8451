"""Time-domain identification: simulation error of the (nonlinear) model on a measured log.

Multiple shooting with CasADi + IPOPT: the log's uniform grid (step h) is cut into intervals of
``interval`` samples; each interval is integrated by classical Runge–Kutta (``substeps`` steps
per sample, the inputs x_i and F_ext linearly interpolated between samples) from its own node
state, and continuity between intervals is a constraint. The decision variables are θ (log or
scaled free parameters) and the node states; the run starts from the equilibrium at the first
input sample (the log must start at rest). The objective is ½‖(x_p,model − x_p,log)/σ‖² over
every sample.

Speed: one Runge–Kutta sample step and its exact derivative (the step's Jacobians by x and θ,
propagated as forward sensitivities) are two small SX functions, compiled to C when a compiler
is found (``jit``, else CasADi's virtual machine) and repeated by ``mapaccum`` inside an interval
and ``map`` over the intervals. IPOPT gets a Gauss–Newton Hessian; the gradient, the constraint
Jacobian and that Hessian come from one evaluation of the sensitivities per iterate (cached).

Model additions (:mod:`.additions`) have state-space forms here: ``delay`` a [2/2] Padé
approximant of exp(−sτ) on the pilot input (order 2: its phase is within 0.1° of ωτ up to
ωτ = 1 rad), ``pilot_lag``/``pilot_lag2`` the PIA lag on the pilot input, ``measurement_lag``
and ``measurement_gain`` on the logged x_p, ``valve_lag`` the spool lag inside the loop (the
spool follows its lever command through 1/(1 + sT_v)). Time constants and delays are kept
above a few samples (:data:`MIN_SAMPLES`) so that the fixed step stays accurate.

Uncertainty as in the frequency domain: the sensitivities dx_p/dθ of the single-shooting run
(the interval sensitivities chained, the initial equilibrium moving with θ) give JᵀJ,
s² = RSS/(n − k) and Student's t intervals. Multi-start: ``starts`` seeded starts in the bounds,
the best objective kept, every start's IPOPT status reported.
"""

from __future__ import annotations

import functools
import shutil
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import casadi as ca
import numpy as np

from swashlab.design.identify.additions import ADDITIONS
from swashlab.design.identify.fit import CONDITION_LIMIT, Unidentifiable, start_line
from swashlab.design.identify.response import FreeParameter
from swashlab.design.optimise.ipopt import IterationCallback
from swashlab.design.progress import SILENT, Progress
from swashlab.models.parameters import PlantParameters
from swashlab.models.plants import PlantKind, build
from swashlab.models.simulation import equilibrium

__all__ = ["COMPILE_SAMPLES", "MIN_SAMPLES", "PADE_ORDER", "TimeFit", "TimeProblem", "time_bounds"]

PADE_ORDER = 2
"""Order of the Padé approximant of the delay in time simulation ([2/2])."""

MIN_SAMPLES = {"delay_s": 4.0, "pilot_lag_s": 2.0, "measurement_lag_s": 2.0, "valve_lag_s": 2.0}
"""Lower bound of a time-domain delay or time constant, in samples (fixed-step accuracy)."""

COMPILE_SAMPLES = 5000
"""Logs this long get their steps compiled to C (a few seconds once, then ~10× faster)."""

_SCALE_M = 0.01
"""Scale of the additions' states [m] (the plant's states are scaled likewise)."""

_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def time_bounds(parameter: FreeParameter, step_s: float) -> FreeParameter:
    """``parameter`` with its lower bound raised to :data:`MIN_SAMPLES` samples of ``step_s``."""
    floor = MIN_SAMPLES.get(parameter.name)
    if floor is None or parameter.low >= floor * step_s:
        return parameter
    low = floor * step_s
    high = max(parameter.high, 2 * low)
    start = min(max(parameter.initial, low), high)
    return FreeParameter(
        parameter.name, parameter.unit, low, high, start, parameter.log, parameter.meaning
    )


def _jit_options() -> dict:
    """Compile to C when a C compiler is on the path (about 10× faster evaluation)."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        return {}
    return {
        "jit": True,
        "compiler": "shell",
        "jit_options": {"flags": ["-O1"], "verbose": False},
    }


@dataclass(frozen=True)
class TimeFit:
    """A time-domain fit: values, 95 % intervals, residual statistics, IPOPT's status."""

    values: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    theta: np.ndarray
    rss: float
    n: int
    k: int
    condition: float
    status: str
    iterations: int
    start_statuses: tuple[str, ...] = field(default=())
    starts_at_best: int = 1

    @property
    def aic(self) -> float:
        return float(self.n * np.log(max(self.rss, 1e-300) / self.n) + 2 * self.k)

    @property
    def bic(self) -> float:
        return float(self.n * np.log(max(self.rss, 1e-300) / self.n) + self.k * np.log(self.n))


class _Cache:
    """The derivatives at the last iterate: IPOPT asks for the gradient, the constraint
    Jacobian and the Hessian at one point in three calls; they share one evaluation."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.key: bytes | None = None
        self.values: list[ca.DM] = []

    def get(self, w: ca.DM, p: ca.DM) -> list[ca.DM]:
        key = np.array(w).tobytes() + np.array(p).tobytes()
        if key != self.key:
            self.values = self.function(w, p)
            self.key = key
        return self.values


class _Cached(ca.Callback):
    """One of IPOPT's derivative functions, read from a :class:`_Cache`."""

    def __init__(self, name, cache, names_in, names_out, sparsity_in, sparsity_out, pick):
        ca.Callback.__init__(self)
        self.cache, self.pick = cache, pick
        self._in, self._out = names_in, names_out
        self._sp_in, self._sp_out = sparsity_in, sparsity_out
        self.construct(name, {})

    def get_n_in(self):
        return len(self._in)

    def get_n_out(self):
        return len(self._out)

    def get_name_in(self, i):
        return self._in[i]

    def get_name_out(self, i):
        return self._out[i]

    def get_sparsity_in(self, i):
        return self._sp_in[i]

    def get_sparsity_out(self, i):
        return self._sp_out[i]

    def eval(self, arg):
        return self.pick(self.cache.get(arg[0], arg[1]), arg)


@dataclass(eq=False)
class TimeProblem:
    """Multiple-shooting least squares of one log (inputs fixed, x_p measured)."""

    kind: PlantKind
    hydraulics: str
    """Valve and chamber model of the closed loop (``build``'s ``hydraulics``)."""
    base: PlantParameters
    """Values of the plant parameters that are not fitted."""
    free: tuple[FreeParameter, ...]
    """The fitted parameters; lower bounds raised by :func:`time_bounds` to what the log's
    step resolves."""
    step_s: float
    """Sample period of the log [s]."""
    samples: int
    interval: int = 50
    """Samples per shooting interval; ``samples - 1`` must be a multiple of it."""
    substeps: int = 1
    """Runge–Kutta steps per sample."""
    additions: tuple[str, ...] = ()
    """Names of the :data:`~.additions.ADDITIONS` in the model."""
    compiled: bool | None = None
    """Compile the sample steps to C; None: when the log has ≥ :data:`COMPILE_SAMPLES` samples."""

    def __post_init__(self) -> None:
        allowed = set(PlantParameters.names())
        for a in self.additions:
            if a not in ADDITIONS:
                raise Unidentifiable(f"time-domain fit: unknown addition {a!r}")
            allowed |= {p.name for p in ADDITIONS[a].parameters}
        for p in self.free:
            if p.name not in allowed:
                raise Unidentifiable(
                    f"time-domain fit: {p.name} is neither a plant parameter nor one of the "
                    f"additions {list(self.additions)}"
                )
        self.free = tuple(time_bounds(p, self.step_s) for p in self.free)
        if self.samples - 1 <= len(self.free):
            names = ", ".join(f.name for f in self.free)
            raise Unidentifiable(
                f"time-domain fit: {len(self.free)} free parameters ({names}) but only "
                f"{self.samples - 1} samples after the first"
            )
        if (self.samples - 1) % self.interval:
            raise ValueError(f"samples - 1 = {self.samples - 1} is no multiple of {self.interval}")

    def with_samples(self, samples: int) -> TimeProblem:
        """The same model on a log of ``samples`` samples, sharing the compiled steps."""
        other = replace(self, samples=samples)
        for name in ("system", "_layout", "_symbols", "_rk4", "_step", "_step_d", "_output"):
            if name in self.__dict__:
                other.__dict__[name] = self.__dict__[name]
        return other

    @property
    def intervals(self) -> int:
        return (self.samples - 1) // self.interval

    @cached_property
    def system(self):
        return build(self.kind, loop="closed", hydraulics=self.hydraulics)

    # ---- the augmented model: plant states, then the additions' states --------------------

    @cached_property
    def _layout(self) -> dict[str, slice]:
        """Where each addition's states sit after the plant's (scaled by 1 cm)."""
        sizes = {"delay": 2, "pilot_lag": 1, "pilot_lag2": 2, "valve_lag": 1, "measurement_lag": 1}
        at, layout = self.system.x.shape[0], {}
        for a in ("delay", "pilot_lag", "pilot_lag2", "valve_lag", "measurement_lag"):
            if a in self.additions:
                layout[a] = slice(at, at + sizes[a])
                at += sizes[a]
        return layout

    @property
    def n_x(self) -> int:
        """Number of states of the augmented model."""
        return self.system.x.shape[0] + sum(s.stop - s.start for s in self._layout.values())

    def _values(self, theta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        """(plant parameter vector, the additions' parameter values) at θ."""
        names = PlantParameters.names()
        entries: list = [ca.DM(v) for v in self.base.vector()]
        extra: dict[str, ca.SX] = {}
        for a in self.additions:
            for p in ADDITIONS[a].parameters:
                extra[p.name] = ca.SX(p.initial)
        for i, f in enumerate(self.free):
            value = ca.exp(theta[i]) if f.log else theta[i] * f.scale
            if f.name in names:
                entries[names.index(f.name)] = value
            else:
                extra[f.name] = value
        return ca.vertcat(*entries), extra

    def _augmented(self, x: ca.SX, u: ca.SX, theta: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(dx/dt, logged x_p [m]) of the plant with its additions."""
        sys, lay = self.system, self._layout
        p, v = self._values(theta)
        n_p = sys.x.shape[0]
        xp_state = sys.index("states", "x_p")
        x_p = x[xp_state] * sys.states[xp_state].scale
        i_xi, i_aux = sys.index("inputs", "x_i"), sys.index("inputs", "x_v_aux")
        x_i = u[i_xi]
        rates = []
        if "delay" in lay:  # [2/2] Padé: y = u − v, ê' = v/τ, v' = 12(u − ê)/τ − 6v/τ
            tau = v["delay_s"]
            e, w = x[lay["delay"].start] * _SCALE_M, x[lay["delay"].start + 1] * _SCALE_M
            rates += [w / tau, 12.0 * (x_i - e) / tau - 6.0 * w / tau]
            x_i = x_i - w
        if "pilot_lag" in lay:
            y = x[lay["pilot_lag"].start] * _SCALE_M
            rates += [(x_i - y) / v["pilot_lag_s"]]
            x_i = y
        if "pilot_lag2" in lay:
            wn = 2 * np.pi * v["pilot_frequency_hz"]
            y, dy = (x[lay["pilot_lag2"].start + j] * _SCALE_M for j in range(2))
            rates += [wn * dy, wn * (x_i - y) - 2 * v["pilot_damping"] * wn * dy]
            x_i = y
        u_plant = [u[j] for j in range(u.shape[0])]
        u_plant[i_xi] = x_i
        if "valve_lag" in lay:  # the spool z follows its command −K_ls(b·x_i + a·x_p)/(a + b)
            names = PlantParameters.names()
            a, b = p[names.index("lever_a")], p[names.index("lever_b")]
            lever = p[names.index("layshaft_ratio")] * (b * x_i + a * x_p) / (a + b)
            z = x[lay["valve_lag"].start] * _SCALE_M
            rates += [(u[i_aux] - lever - z) / v["valve_lag_s"]]
            u_plant[i_aux] = z + lever
        u_plant = ca.vertcat(*u_plant)
        plant_rate = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])(x[:n_p], u_plant, p)
        out = ca.Function("h", [sys.x, sys.u, sys.p], [sys.y[sys.index("outputs", "x_p")]])(
            x[:n_p], u_plant, p
        )
        if "measurement_lag" in lay:
            z = x[lay["measurement_lag"].start] * _SCALE_M
            rates += [(out - z) / v["measurement_lag_s"]]
            out = z
        if "measurement_gain" in self.additions:
            out = out * v["measurement_gain"]
        scaled = [r / _SCALE_M for r in rates]
        return ca.vertcat(plant_rate, *scaled), out

    @cached_property
    def _symbols(self) -> tuple[ca.SX, ...]:
        sys = self.system
        n_u = sys.u.shape[0]
        return (
            ca.SX.sym("x", self.n_x),
            ca.SX.sym("u0", n_u),
            ca.SX.sym("u1", n_u),
            ca.SX.sym("theta", len(self.free)),
        )

    @cached_property
    def _rk4(self) -> tuple[ca.SX, ca.SX]:
        """(state after one sample, logged x_p there) as SX of (x, u0, u1, θ)."""
        x0, u0, u1, th = self._symbols
        rhs = ca.Function("F", [x0, u0, th], [self._augmented(x0, u0, th)[0]])
        out = ca.Function("H", [x0, u0, th], [self._augmented(x0, u0, th)[1]])
        h = self.step_s / self.substeps
        x = x0
        for s in range(self.substeps):
            a0 = s / self.substeps
            du = u1 - u0
            ua, um = u0 + a0 * du, u0 + (a0 + 0.5 / self.substeps) * du
            ub = u0 + (a0 + 1.0 / self.substeps) * du
            k1 = rhs(x, ua, th)
            k2 = rhs(x + 0.5 * h * k1, um, th)
            k3 = rhs(x + 0.5 * h * k2, um, th)
            k4 = rhs(x + h * k3, ub, th)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, out(x, u1, th)

    @property
    def _compile_options(self) -> dict:
        compiled = self.samples >= COMPILE_SAMPLES if self.compiled is None else self.compiled
        return _jit_options() if compiled else {}

    @cached_property
    def _step(self) -> ca.Function:
        """step(x, u0, u1, θ) -> (x at the next sample, x_p there)."""
        x_next, y = self._rk4
        options = {"cse": True, **self._compile_options}
        return ca.Function("step", [*self._symbols], [x_next, y], options)

    @cached_property
    def _step_d(self) -> ca.Function:
        """The step with forward sensitivities: z = [x, vec Sx, vec Sθ] -> next z and the row
        [x_p, ∂x_p/∂x0, ∂x_p/∂θ] (the exact derivative of the discrete map)."""
        x0, u0, u1, th = self._symbols
        n, k = self.n_x, len(self.free)
        x_next, y = self._rk4
        sx, st = ca.SX.sym("Sx", n, n), ca.SX.sym("St", n, k)
        jx, jt = ca.jacobian(x_next, x0), ca.jacobian(x_next, th)
        sx1, st1 = jx @ sx, jx @ st + jt
        # x_p at the next sample as a function of that sample's state
        y_at = ca.Function("y", [x0, u1, th], [self._augmented(x0, u1, th)[1]])
        xs = ca.SX.sym("xs", n)
        yv = y_at(xs, u1, th)
        hx = ca.Function("hx", [xs, u1, th], [ca.jacobian(yv, xs), ca.jacobian(yv, th)])
        cx, ct = hx(x_next, u1, th)
        z = ca.vertcat(x0, ca.vec(sx), ca.vec(st))
        z1 = ca.vertcat(x_next, ca.vec(sx1), ca.vec(st1))
        row = ca.vertcat(y, (cx @ sx1).T, (cx @ st1 + ct).T)
        options = {"cse": True, **self._compile_options}
        return ca.Function("step_d", [z, u0, u1, th], [z1, row], options)

    @cached_property
    def _interval_function(self) -> ca.Function:
        """Φ(x0, U, θ) -> (state at the interval's end, x_p at its samples 1..M)."""
        m, n_u = self.interval, self.system.u.shape[0]
        x0 = ca.MX.sym("x0", self.n_x)
        u = ca.MX.sym("u", n_u, m + 1)
        th = ca.MX.sym("theta", len(self.free))
        xs, ys = self._step.mapaccum("acc", m)(x0, u[:, :m], u[:, 1:], ca.repmat(th, 1, m))
        return ca.Function("phi", [x0, u, th], [xs[:, -1], ys.T], ["x0", "u", "theta"], ["xf", "y"])

    @cached_property
    def _sensitivity_function(self) -> ca.Function:
        """Φ's exact Jacobians: (∂x_f/∂x0, ∂x_f/∂θ, ∂x_p/∂x0 and ∂x_p/∂θ at samples 1..M)."""
        m, n_u, n, k = self.interval, self.system.u.shape[0], self.n_x, len(self.free)
        x0 = ca.MX.sym("x0", n)
        u = ca.MX.sym("u", n_u, m + 1)
        th = ca.MX.sym("theta", k)
        z0 = ca.vertcat(x0, ca.vec(ca.DM.eye(n)), ca.DM.zeros(n * k))
        zs, rows = self._step_d.mapaccum("acc", m)(z0, u[:, :m], u[:, 1:], ca.repmat(th, 1, m))
        last = zs[:, -1]
        sx = ca.reshape(last[n : n + n * n], n, n)
        st = ca.reshape(last[n + n * n :], n, k)
        outputs = [sx, st, rows[1 : 1 + n, :].T, rows[1 + n :, :].T]
        return ca.Function("phi_d", [x0, u, th], outputs)

    def _inputs(self, x_i: np.ndarray, f_ext: np.ndarray) -> np.ndarray:
        n_u = self.system.u.shape[0]
        u = np.zeros((n_u, self.samples))
        u[self.system.index("inputs", "x_i")] = x_i
        u[self.system.index("inputs", "F_ext")] = f_ext
        return u

    def _blocks(self, u: np.ndarray) -> np.ndarray:
        """Inputs per interval, shape (n_u, (M + 1)·N): each interval's M + 1 samples."""
        m = self.interval
        return np.hstack([u[:, j * m : j * m + m + 1] for j in range(self.intervals)])

    @cached_property
    def _run(self) -> ca.Function:
        """run(x0, U_blocks, θ) -> (x_p at samples 1..N·M, the interval-end states)."""
        acc = self._interval_function.mapaccum("acc", self.intervals, [0], [0])
        x0 = ca.MX.sym("x0", self.n_x)
        blocks = ca.MX.sym("U", self.system.u.shape[0], (self.interval + 1) * self.intervals)
        th = ca.MX.sym("theta", len(self.free))
        nodes, y = acc(x0, blocks, th)
        return ca.Function("run", [x0, blocks, th], [ca.reshape(y, -1, 1), nodes])

    @cached_property
    def _equilibrium_jacobians(self) -> ca.Function:
        """(f, ∂f/∂x, ∂f/∂θ) at a state: the equilibrium moves by −(∂f/∂x)⁻¹·∂f/∂θ with θ."""
        x, u, _, th = self._symbols
        rhs = self._augmented(x, u, th)[0]
        return ca.Function("eq_d", [x, u, th], [rhs, ca.jacobian(rhs, x), ca.jacobian(rhs, th)])

    def initial_state(self, theta: np.ndarray, u0: np.ndarray) -> np.ndarray:
        """The augmented model's equilibrium at the constant input ``u0`` (scaled states)."""
        values = {f.name: f.from_theta(t) for f, t in zip(self.free, theta, strict=True)}
        plant = {k: v for k, v in values.items() if k in PlantParameters.names()}
        x_plant = equilibrium(self.system, self.base.replace(**plant), u0)
        x = np.r_[x_plant, np.zeros(self.n_x - x_plant.size)]
        lay = self._layout
        x_i0 = u0[self.system.index("inputs", "x_i")] / _SCALE_M
        for a in ("delay", "pilot_lag", "pilot_lag2"):
            if a in lay:
                x[lay[a].start] = x_i0
        for _ in range(20):  # Newton on the augmented model (the lag states)
            f, fx, _ = (np.array(m) for m in self._equilibrium_jacobians(x, u0, theta))
            if np.abs(f).max() < 1e-12:
                break
            x = x - np.linalg.solve(fx, f.ravel())
        return x

    def simulate(self, theta: np.ndarray, x_i: np.ndarray, f_ext: np.ndarray) -> np.ndarray:
        """Logged x_p [m] at every sample (the first from the initial equilibrium)."""
        u = self._inputs(x_i, f_ext)
        x0 = self.initial_state(theta, u[:, 0])
        y, _ = self._run(x0, self._blocks(u), theta)
        y0 = float(self._output(x0, u[:, 0], theta))
        return np.r_[y0, np.array(y).ravel()]

    @cached_property
    def _output(self) -> ca.Function:
        """Logged x_p [m] at a state and input: H(x, u, θ)."""
        x, u, _, th = self._symbols
        return ca.Function("H", [x, u, th], [self._augmented(x, u, th)[1]])

    def sensitivities(
        self, theta: np.ndarray, x_i: np.ndarray, f_ext: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x_p at samples 1…, d x_p/dθ) of the run from the equilibrium, which moves with θ:
        the interval sensitivities chained, S_{j+1} = A_j S_j + B_j."""
        u = self._inputs(x_i, f_ext)
        blocks = self._blocks(u)
        x0 = self.initial_state(theta, u[:, 0])
        y, nodes = self._run(x0, blocks, theta)
        nodes = np.c_[x0, np.array(nodes)][:, : self.intervals]
        n_int = self.intervals
        ax, at, yx, yt = (
            np.array(m)
            for m in self._sensitivity_function.map(n_int)(
                nodes, blocks, np.tile(theta, (n_int, 1)).T
            )
        )
        _, fx, ft = (np.array(m) for m in self._equilibrium_jacobians(x0, u[:, 0], theta))
        s = -np.linalg.solve(fx, ft)
        n, k = self.n_x, len(self.free)
        rows = []
        for j in range(n_int):
            rows.append(yx[:, j * n : (j + 1) * n] @ s + yt[:, j * k : (j + 1) * k])
            s = ax[:, j * n : (j + 1) * n] @ s + at[:, j * k : (j + 1) * k]
        return np.array(y).ravel(), np.vstack(rows)

    def _jacobians(self, nodes, blocks, theta, sigma) -> tuple[ca.MX, ca.MX]:
        """Sparse Jacobians of the residuals and the constraints in w = [θ, X_0 … X_N],
        assembled from the per-interval sensitivities."""
        n_x, k = self.n_x, len(self.free)
        n_int = self.intervals
        x0, u, _, th = self._symbols
        rhs, out = self._augmented(x0, u, th)
        node_d = ca.Function(
            "node_d",
            [x0, u, th],
            [
                ca.jacobian(rhs, x0),
                ca.jacobian(rhs, th),
                ca.jacobian(out, x0),
                ca.jacobian(out, th),
            ],
        )
        ax, at, yx, yt = self._sensitivity_function.map(n_int)(
            nodes[:, :n_int], blocks, ca.repmat(theta, 1, n_int)
        )
        fx, ft, hx, ht = node_d(nodes[:, 0], blocks[:, 0], theta)
        ax_blocks = ca.horzsplit(ax, n_x)
        yx_blocks = ca.horzsplit(yx, n_x)
        at_rows = ca.vertcat(ft, *ca.horzsplit(at, k))
        yt_rows = ca.vertcat(ht, *ca.horzsplit(yt, k))
        n_r, n_g = self.samples, n_x * (n_int + 1)
        jr_x = ca.horzcat(ca.diagcat(ca.vertcat(hx, yx_blocks[0]), *yx_blocks[1:]), ca.MX(n_r, n_x))
        jg_x = ca.horzcat(
            ca.diagcat(ca.vertcat(fx, ax_blocks[0]), *ax_blocks[1:]), ca.MX(n_g, n_x)
        ) - ca.vertcat(ca.MX(n_x, n_g), ca.horzcat(ca.MX(n_g - n_x, n_x), ca.MX.eye(n_g - n_x)))
        return ca.horzcat(yt_rows, jr_x) / sigma, ca.horzcat(at_rows, jg_x)

    @cached_property
    def solver(self) -> ca.Function:
        """IPOPT on w = [θ, X_0 … X_N] with p = [x_p log, input blocks, σ]: the node X_0 is
        the equilibrium at u(0) (a constraint), the others continuity constraints. The
        gradient, constraint Jacobian and Gauss–Newton Hessian share one evaluation."""
        n_x, n_u = self.n_x, self.system.u.shape[0]
        m, n_int = self.interval, self.intervals
        phi = self._interval_function
        x, u, _, th = self._symbols
        rhs_out = ca.Function("F", [x, u, th], list(self._augmented(x, u, th)))
        theta = ca.MX.sym("theta", len(self.free))
        nodes = ca.MX.sym("X", n_x, n_int + 1)
        y_meas = ca.MX.sym("y", self.samples)
        blocks = ca.MX.sym("U", n_u, (m + 1) * n_int)
        sigma = ca.MX.sym("sigma")
        u0 = blocks[:, 0]
        xf, y = phi.map(n_int)(nodes[:, :n_int], blocks, ca.repmat(theta, 1, n_int))
        f0, y0 = rhs_out(nodes[:, 0], u0, theta)
        y = ca.vertcat(y0, ca.reshape(y, -1, 1))
        r = (y - y_meas) / sigma
        g = ca.vertcat(f0, ca.reshape(xf - nodes[:, 1:], -1, 1))
        w = ca.vertcat(theta, ca.reshape(nodes, -1, 1))
        p = ca.vertcat(y_meas, ca.reshape(blocks, -1, 1), sigma)
        objective = 0.5 * ca.sumsqr(r)
        fg = ca.Function("fg", [w, p], [objective, g])
        wf, pf = ca.MX.sym("w", w.shape[0]), ca.MX.sym("p", p.shape[0])
        f_sym, g_sym = fg(wf, pf)
        nlp = {"x": wf, "p": pf, "f": f_sym, "g": g_sym}
        jac_r, jac_g = self._jacobians(nodes, blocks, theta, sigma)
        self._parts = ([w, p], r, g, jac_r, jac_g)
        # Gauss–Newton Hessian JᵀJ: exact first derivatives, no second ones
        hess = ca.triu(ca.mtimes(jac_r.T, jac_r))
        derivatives = ca.Function(
            "derivatives", [w, p], [objective, ca.mtimes(jac_r.T, r), g, jac_g, hess]
        )
        cache = _Cache(derivatives)
        sp_w, sp_p = ca.Sparsity.dense(w.shape[0]), ca.Sparsity.dense(p.shape[0])
        sp_1 = ca.Sparsity.dense(1)
        sp_lg = ca.Sparsity.dense(g.shape[0])
        sp = [derivatives.sparsity_out(i) for i in range(5)]
        self._callbacks = (
            _Cached(
                "grad_f",
                cache,
                ["x", "p"],
                ["f", "grad_f_x"],
                [sp_w, sp_p],
                [sp_1, sp[1]],
                lambda v, a: [v[0], v[1]],
            ),
            _Cached(
                "jac_g",
                cache,
                ["x", "p"],
                ["g", "jac_g_x"],
                [sp_w, sp_p],
                [sp[2], sp[3]],
                lambda v, a: [v[2], v[3]],
            ),
            _Cached(
                "gn_hess",
                cache,
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
                [sp_w, sp_p, sp_1, sp_lg],
                [sp[4]],
                lambda v, a: [a[2] * v[4]],
            ),
        )
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200,
            "grad_f": self._callbacks[0],
            "jac_g": self._callbacks[1],
            "hess_lag": self._callbacks[2],
            "iteration_callback": self.iterations,
        }
        return ca.nlpsol("time_fit", "ipopt", nlp, options)

    @cached_property
    def iterations(self) -> IterationCallback:
        """IPOPT's per-iteration callback of :attr:`solver` (a long log's start takes a minute:
        its iterations are shown)."""
        nodes = self.n_x * (self.intervals + 1)
        return IterationCallback(len(self.free) + nodes, nodes, sign=1.0)

    def jacobian_check(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
        """(assembled J_r, AD J_r, assembled J_g, AD J_g) at (w, p), dense, for tests."""
        _ = self.solver
        args, r, g, jac_r, jac_g = self._parts
        check = ca.Function(
            "check", args, [jac_r, jac_g, ca.jacobian(r, args[0]), ca.jacobian(g, args[0])]
        )
        jr, jg, jr_ad, jg_ad = (np.array(ca.densify(m)) for m in check(w, p))
        return jr, jr_ad, jg, jg_ad

    def starts(self, count: int, seed: int, theta0: np.ndarray | None = None) -> np.ndarray:
        """``count`` starts in θ: the given (or the parameters' initial) one, then seeded
        uniform draws within the bounds."""
        first = np.array([f.to_theta(f.initial) for f in self.free]) if theta0 is None else theta0
        lo = np.array([f.theta_bounds()[0] for f in self.free])
        hi = np.array([f.theta_bounds()[1] for f in self.free])
        rng = np.random.default_rng(seed)
        draws = [lo + (hi - lo) * rng.uniform(size=lo.size) for _ in range(count - 1)]
        return np.array([np.clip(first, lo, hi), *draws])

    def fit(
        self,
        x_i: np.ndarray,
        f_ext: np.ndarray,
        x_p: np.ndarray,
        sigma_m: float,
        theta0: np.ndarray | None = None,
        *,
        starts: int = 1,
        seed: int = 0,
        progress: Progress = SILENT,
    ) -> TimeFit:
        """Fit θ to the measured x_p [m] with noise σ [m] (multiple shooting, IPOPT), from
        ``starts`` starts; the best objective is kept, every start's status reported (and
        told to ``progress``, one line per start)."""
        n_x, n_int = self.n_x, self.intervals
        u = self._inputs(x_i, f_ext)
        blocks = self._blocks(u)
        lo = np.array([f.theta_bounds()[0] for f in self.free])
        hi = np.array([f.theta_bounds()[1] for f in self.free])
        n_w = n_x * (n_int + 1)
        p = np.r_[x_p, blocks.ravel(order="F"), sigma_m]
        results = []
        label = "+".join(self.additions) or "none"
        guesses = self.starts(starts, seed, theta0)
        for i, start in enumerate(guesses, start=1):
            began = time.perf_counter()
            try:  # nodes on the single-shooting run at the start
                first = self.initial_state(start, u[:, 0])
                nodes = np.array(self._run(first, blocks, start)[1])
            except (RuntimeError, np.linalg.LinAlgError):
                results.append((np.inf, start, "Equilibrium_Not_Found", 0))
                progress.note(
                    start_line(label, i, len(guesses), "Equilibrium_Not_Found", 0, np.inf, 0)
                )
                continue
            self.iterations.count = 0
            self.iterations.listener = functools.partial(
                _iteration_step, progress, i - 1, f"{label}, start {i} of {len(guesses)}"
            )
            sol = self.solver(
                x0=np.r_[start, first, nodes.T.ravel()],
                p=p,
                lbx=np.r_[lo, -np.inf * np.ones(n_w)],
                ubx=np.r_[hi, np.inf * np.ones(n_w)],
                lbg=0,
                ubg=0,
            )
            stats = self.solver.stats()
            theta = np.array(sol["x"]).ravel()[: len(self.free)]
            results.append(
                (float(sol["f"]), theta, stats["return_status"], int(stats["iter_count"]))
            )
            took = time.perf_counter() - began
            progress.note(
                start_line(label, i, len(guesses), *results[-1][2:], results[-1][0], took)
            )
        ok = [i for i, r in enumerate(results) if r[2] in _SUCCESS] or list(range(len(results)))
        best = min(ok, key=lambda i: results[i][0])
        _, theta_hat, status, iterations = results[best]
        at_best = sum(
            1 for r in results if r[2] in _SUCCESS and r[0] <= results[best][0] * (1 + 1e-6) + 1e-9
        )
        fit = self._statistics(theta_hat, x_i, f_ext, x_p, sigma_m, status, iterations)
        return replace(fit, start_statuses=tuple(r[2] for r in results), starts_at_best=at_best)

    def _statistics(self, theta, x_i, f_ext, x_p, sigma_m, status, iterations) -> TimeFit:
        from scipy.special import stdtrit

        y, jac = self.sensitivities(theta, x_i, f_ext)
        r = (y - x_p[1:]) / sigma_m
        jac = np.array(jac) / sigma_m
        n, k = r.size, theta.size
        singular = np.linalg.svd(jac, compute_uv=False)
        condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
        if not condition <= CONDITION_LIMIT:
            names = ", ".join(f.name for f in self.free)
            raise Unidentifiable(
                f"time-domain fit: parameters {names} are not identifiable from this log "
                f"(Jacobian condition {condition:.3g})"
            )
        rss = float(r @ r)
        s2 = rss / (n - k)
        std = np.sqrt(np.diag(s2 * np.linalg.inv(jac.T @ jac)))
        q = float(stdtrit(n - k, 0.975))
        intervals = {}
        for f, t, sd in zip(self.free, theta, std, strict=True):
            a, b = f.from_theta(t - q * sd), f.from_theta(t + q * sd)
            intervals[f.name] = (min(a, b), max(a, b))
        values = {f.name: f.from_theta(t) for f, t in zip(self.free, theta, strict=True)}
        return TimeFit(values, intervals, theta, rss, n, k, condition, status, iterations)


def _iteration_step(progress: Progress, done: int, start: str, k: int, cost: float) -> None:
    """One IPOPT iteration of a time-domain start, as a progress step (shown at most once a
    second by the CLI's lines)."""
    progress.step(done, start=start, iteration=k, cost=cost)
