"""Time-domain identification: simulation error of the (nonlinear) model on a measured log.

Multiple shooting with CasADi + IPOPT: the log's uniform grid (step h) is cut into intervals of
``interval`` samples; each interval is integrated by classical Runge–Kutta (``substeps`` steps
per sample, the inputs x_i and F_ext linearly interpolated between samples) from its own node
state, and continuity between intervals is a constraint. The decision variables are θ (log or
scaled free plant parameters) and the node states; the run starts from the equilibrium at the
first input sample (the log must start at rest). The objective is ½‖(x_p,model − x_p,log)/σ‖²
over every sample. Uncertainty as in the frequency domain: the sensitivities dx_p/dθ of the
single-shooting simulation (forward mode through ``mapaccum``) give JᵀJ, s² = RSS/(n − k) and
Student's t intervals.

Only plant parameters are fitted here; the additions (a Padé delay, a PIA lag) have no time
form yet.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from swashlab.design.identify.fit import CONDITION_LIMIT, Unidentifiable
from swashlab.design.identify.response import FreeParameter
from swashlab.models.parameters import PlantParameters
from swashlab.models.plants import PlantKind, build
from swashlab.models.simulation import equilibrium

__all__ = ["TimeFit", "TimeProblem"]

_SX_OPTIONS = {"cse": True}
"""Common subexpressions eliminated: the Runge–Kutta stages share most of their work."""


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


@dataclass(eq=False)
class TimeProblem:
    """Multiple-shooting least squares of one log (inputs fixed, x_p measured)."""

    kind: PlantKind
    hydraulics: str
    base: PlantParameters
    free: tuple[FreeParameter, ...]
    step_s: float
    samples: int
    interval: int = 50
    substeps: int = 1

    def __post_init__(self) -> None:
        for p in self.free:
            if p.name not in PlantParameters.names():
                raise Unidentifiable(f"time-domain fit: {p.name} is not a plant parameter")
        if (self.samples - 1) % self.interval:
            raise ValueError(f"samples - 1 = {self.samples - 1} is no multiple of {self.interval}")

    @property
    def intervals(self) -> int:
        return (self.samples - 1) // self.interval

    @cached_property
    def system(self):
        return build(self.kind, loop="closed", hydraulics=self.hydraulics)

    def _parameters(self, theta: ca.SX | ca.MX):
        names = PlantParameters.names()
        entries: list = [ca.DM(v) for v in self.base.vector()]
        for i, f in enumerate(self.free):
            entries[names.index(f.name)] = ca.exp(theta[i]) if f.log else theta[i] * f.scale
        return ca.vertcat(*entries)

    @cached_property
    def _interval_function(self) -> ca.Function:
        """Φ(x0, U, θ) -> (state at the interval's end, x_p at its samples 1..M)."""
        sys = self.system
        n_x, n_u = sys.x.shape[0], sys.u.shape[0]
        f = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])
        h_out = ca.Function("h", [sys.x, sys.u, sys.p], [sys.y[sys.index("outputs", "x_p")]])
        x0 = ca.SX.sym("x0", n_x)
        u = ca.SX.sym("u", n_u, self.interval + 1)
        theta = ca.SX.sym("theta", len(self.free))
        p = self._parameters(theta)
        h = self.step_s / self.substeps
        x = x0
        outputs = []
        for k in range(self.interval):
            for s in range(self.substeps):
                a0 = s / self.substeps
                ua = u[:, k] + a0 * (u[:, k + 1] - u[:, k])
                um = u[:, k] + (a0 + 0.5 / self.substeps) * (u[:, k + 1] - u[:, k])
                ub = u[:, k] + (a0 + 1.0 / self.substeps) * (u[:, k + 1] - u[:, k])
                k1 = f(x, ua, p)
                k2 = f(x + 0.5 * h * k1, um, p)
                k3 = f(x + 0.5 * h * k2, um, p)
                k4 = f(x + h * k3, ub, p)
                x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            outputs.append(h_out(x, u[:, k + 1], p))
        return ca.Function(
            "phi",
            [x0, u, theta],
            [x, ca.vertcat(*outputs)],
            ["x0", "u", "theta"],
            ["xf", "y"],
            _SX_OPTIONS,
        )

    @cached_property
    def _sensitivity_function(self) -> ca.Function:
        """Φ's exact Jacobians (x_f and x_p by x0 and θ), propagated through every Runge–Kutta
        stage with the right-hand side's Jacobians (the derivative of the discrete map)."""
        sys = self.system
        n_x, n_u, k = sys.x.shape[0], sys.u.shape[0], len(self.free)
        xs, us, ths = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("th", k)
        p = self._parameters(ths)
        rhs = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])(xs, us, p)
        fd = ca.Function("fd", [xs, us, ths], [rhs, ca.jacobian(rhs, xs), ca.jacobian(rhs, ths)])
        y_fn = ca.Function("h", [sys.x, sys.u, sys.p], [sys.y[sys.index("outputs", "x_p")]])
        yv = y_fn(xs, us, p)
        yd = ca.Function("yd", [xs, us, ths], [ca.jacobian(yv, xs), ca.jacobian(yv, ths)])
        x0 = ca.SX.sym("x0", n_x)
        u = ca.SX.sym("u", n_u, self.interval + 1)
        th = ca.SX.sym("theta", k)
        h = self.step_s / self.substeps
        x, sx, st = x0, ca.SX.eye(n_x), ca.SX.zeros(n_x, k)
        rows_x, rows_t = [], []
        for j in range(self.interval):
            for s in range(self.substeps):
                a0 = s / self.substeps
                du = u[:, j + 1] - u[:, j]
                ua = u[:, j] + a0 * du
                um = u[:, j] + (a0 + 0.5 / self.substeps) * du
                ub = u[:, j] + (a0 + 1.0 / self.substeps) * du
                k1, a1, b1 = fd(x, ua, th)
                d1x, d1t = a1 @ sx, a1 @ st + b1
                k2, a2, b2 = fd(x + 0.5 * h * k1, um, th)
                d2x, d2t = a2 @ (sx + 0.5 * h * d1x), a2 @ (st + 0.5 * h * d1t) + b2
                k3, a3, b3 = fd(x + 0.5 * h * k2, um, th)
                d3x, d3t = a3 @ (sx + 0.5 * h * d2x), a3 @ (st + 0.5 * h * d2t) + b3
                k4, a4, b4 = fd(x + h * k3, ub, th)
                d4x, d4t = a4 @ (sx + h * d3x), a4 @ (st + h * d3t) + b4
                x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                sx = sx + h / 6.0 * (d1x + 2 * d2x + 2 * d3x + d4x)
                st = st + h / 6.0 * (d1t + 2 * d2t + 2 * d3t + d4t)
            cx, ct = yd(x, u[:, j + 1], th)
            rows_x.append(cx @ sx)
            rows_t.append(cx @ st + ct)
        outputs = [sx, st, ca.vertcat(*rows_x), ca.vertcat(*rows_t)]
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

    def _shooting_graph(self) -> tuple[list[ca.MX], ca.MX, ca.MX]:
        """([x0, U_blocks, θ], x_p at samples 1..N·M, interval-end states): one ``mapaccum``."""
        n_x, n_u = self.system.x.shape[0], self.system.u.shape[0]
        acc = self._interval_function.mapaccum("acc", self.intervals, [0], [0])
        x0 = ca.MX.sym("x0", n_x)
        blocks = ca.MX.sym("U", n_u, (self.interval + 1) * self.intervals)
        th = ca.MX.sym("theta", len(self.free))
        nodes, y = acc(x0, blocks, th)
        return [x0, blocks, th], ca.reshape(y, -1, 1), nodes

    @cached_property
    def _run(self) -> ca.Function:
        """run(x0, U_blocks, θ) -> (x_p at samples 1..N·M, the interval-end states)."""
        args, y, nodes = self._shooting_graph()
        return ca.Function("run", args, [y, nodes])

    @cached_property
    def _run_jacobians(self) -> ca.Function:
        """(x0, U_blocks, θ) -> (x_p at samples 1..N·M, ∂x_p/∂θ, ∂x_p/∂x0)."""
        args, y, _ = self._shooting_graph()
        return ca.Function("run_d", args, [y, ca.jacobian(y, args[2]), ca.jacobian(y, args[0])])

    @cached_property
    def _equilibrium_jacobians(self) -> ca.Function:
        """(∂f/∂x, ∂f/∂θ) at a state: the equilibrium moves by −(∂f/∂x)⁻¹·∂f/∂θ with θ."""
        sys = self.system
        x = ca.SX.sym("x", sys.x.shape[0])
        u = ca.SX.sym("u", sys.u.shape[0])
        th = ca.SX.sym("th", len(self.free))
        rhs = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])(x, u, self._parameters(th))
        return ca.Function("eq_d", [x, u, th], [ca.jacobian(rhs, x), ca.jacobian(rhs, th)])

    def sensitivities(
        self, theta: np.ndarray, x_i: np.ndarray, f_ext: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x_p at samples 1…, d x_p/dθ) of the run from the equilibrium, which moves with θ."""
        u = self._inputs(x_i, f_ext)
        x0 = self.initial_state(theta, u[:, 0])
        y, jac_theta, jac_x0 = self._run_jacobians(x0, self._blocks(u), theta)
        fx, ft = (np.array(m) for m in self._equilibrium_jacobians(x0, u[:, 0], theta))
        dx0 = -np.linalg.solve(fx, ft)
        return np.array(y).ravel(), np.array(jac_theta) + np.array(jac_x0) @ dx0

    def initial_state(self, theta: np.ndarray, u0: np.ndarray) -> np.ndarray:
        values = {f.name: f.from_theta(t) for f, t in zip(self.free, theta, strict=True)}
        return equilibrium(self.system, self.base.replace(**values), u0)

    def simulate(self, theta: np.ndarray, x_i: np.ndarray, f_ext: np.ndarray) -> np.ndarray:
        """x_p [m] at every sample (the first from the initial equilibrium)."""
        u = self._inputs(x_i, f_ext)
        x0 = self.initial_state(theta, u[:, 0])
        y, _ = self._run(x0, self._blocks(u), theta)
        index = self.system.index("states", "x_p")
        x_p0 = x0[index] * self.system.states[index].scale
        return np.r_[x_p0, np.array(y).ravel()]

    def _jacobians(self, nodes, blocks, theta, sigma) -> tuple[ca.MX, ca.MX]:
        """Sparse Jacobians of the residuals and the constraints in w = [θ, X_0 … X_N],
        assembled from per-interval SX Jacobians (one pass each instead of AD through map)."""
        sys = self.system
        n_x, n_u, k = sys.x.shape[0], sys.u.shape[0], len(self.free)
        m, n_int = self.interval, self.intervals
        x0 = ca.SX.sym("x0", n_x)
        u = ca.SX.sym("u", n_u, m + 1)
        th = ca.SX.sym("th", k)
        phi_d = self._sensitivity_function
        p = self._parameters(th)
        rhs = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])(x0, u[:, 0], p)
        out = ca.Function("h", [sys.x, sys.u, sys.p], [sys.y[sys.index("outputs", "x_p")]])(
            x0, u[:, 0], p
        )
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
        ax, at, yx, yt = phi_d.map(n_int)(nodes[:, :n_int], blocks, ca.repmat(theta, 1, n_int))
        fx, ft, hx, ht = node_d(nodes[:, 0], blocks[:, : m + 1], theta)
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
        """IPOPT on w = [θ, X_0 … X_N] with p = [x_p log, input blocks, u(0)]: the node X_0 is
        the equilibrium at u(0) (a constraint), the others continuity constraints."""
        sys = self.system
        n_x, n_u = sys.x.shape[0], sys.u.shape[0]
        m, n_int = self.interval, self.intervals
        phi = self._interval_function
        f = ca.Function("f", [sys.x, sys.u, sys.p], [sys.rhs])
        h_out = ca.Function("h", [sys.x, sys.u, sys.p], [sys.y[sys.index("outputs", "x_p")]])
        theta = ca.MX.sym("theta", len(self.free))
        nodes = ca.MX.sym("X", n_x, n_int + 1)
        y_meas = ca.MX.sym("y", self.samples)
        blocks = ca.MX.sym("U", n_u, (m + 1) * n_int)
        sigma = ca.MX.sym("sigma")
        p = self._parameters(theta)
        u0 = blocks[:, 0]
        xf, y = phi.map(n_int)(nodes[:, :n_int], blocks, ca.repmat(theta, 1, n_int))
        y = ca.vertcat(h_out(nodes[:, 0], u0, p), ca.reshape(y, -1, 1))
        r = (y - y_meas) / sigma
        g = ca.vertcat(f(nodes[:, 0], u0, p), ca.reshape(xf - nodes[:, 1:], -1, 1))
        w = ca.vertcat(theta, ca.reshape(nodes, -1, 1))
        nlp = {
            "x": w,
            "p": ca.vertcat(y_meas, ca.reshape(blocks, -1, 1), sigma),
            "f": 0.5 * ca.sumsqr(r),
            "g": g,
        }
        jac_r, jac_g = self._jacobians(nodes, blocks, theta, sigma)
        args, names = [w, nlp["p"]], ["x", "p"]
        self._parts = (args, r, g, jac_r, jac_g)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
        jac_g_fn = ca.Function("jac_g", args, [g, jac_g], names, ["g", "jac_g_x"])
        # Gauss–Newton Hessian λ_f·JᵀJ: exact first derivatives, no second ones
        hess = ca.Function(
            "gn",
            [*args, lam_f, lam_g],
            [ca.triu(lam_f * ca.mtimes(jac_r.T, jac_r))],
            [*names, "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200,
            "hess_lag": hess,
            "jac_g": jac_g_fn,
        }
        return ca.nlpsol("time_fit", "ipopt", nlp, options)

    def jacobian_check(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
        """(assembled J_r, AD J_r, assembled J_g, AD J_g) at (w, p), dense, for tests."""
        _ = self.solver
        args, r, g, jac_r, jac_g = self._parts
        check = ca.Function(
            "check", args, [jac_r, jac_g, ca.jacobian(r, args[0]), ca.jacobian(g, args[0])]
        )
        jr, jg, jr_ad, jg_ad = (np.array(ca.densify(m)) for m in check(w, p))
        return jr, jr_ad, jg, jg_ad

    def fit(
        self,
        x_i: np.ndarray,
        f_ext: np.ndarray,
        x_p: np.ndarray,
        sigma_m: float,
        theta0: np.ndarray | None = None,
    ) -> TimeFit:
        """Fit θ to the measured x_p [m] with noise σ [m] (multiple shooting, IPOPT)."""
        n_x = self.system.x.shape[0]
        n_int = self.intervals
        if theta0 is None:
            theta0 = np.array([f.to_theta(f.initial) for f in self.free])
        u = self._inputs(x_i, f_ext)
        blocks = self._blocks(u)
        lo = np.array([f.theta_bounds()[0] for f in self.free])
        hi = np.array([f.theta_bounds()[1] for f in self.free])
        start = self.initial_state(theta0, u[:, 0])  # nodes on the single-shooting run at θ0
        nodes = np.array(self._run(start, blocks, theta0)[1])
        node_guess = [start, *nodes.T]
        n_w = n_x * (n_int + 1)
        sol = self.solver(
            x0=np.r_[theta0, np.concatenate(node_guess)],
            p=np.r_[x_p, blocks.ravel(order="F"), sigma_m],
            lbx=np.r_[lo, -np.inf * np.ones(n_w)],
            ubx=np.r_[hi, np.inf * np.ones(n_w)],
            lbg=0,
            ubg=0,
        )
        stats = self.solver.stats()
        theta_hat = np.array(sol["x"]).ravel()[: len(self.free)]
        return self._statistics(theta_hat, x_i, f_ext, x_p, sigma_m, stats)

    def _statistics(self, theta, x_i, f_ext, x_p, sigma_m, stats) -> TimeFit:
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
        return TimeFit(
            values,
            intervals,
            theta,
            rss,
            n,
            k,
            condition,
            stats["return_status"],
            int(stats["iter_count"]),
        )
