"""Gradient-based design with CasADi + IPOPT: maximise a −3 dB bandwidth under smooth constraints.

The metrics are not smooth functions of the design when read off a grid, so the problem is
posed with the crossing frequency itself as a decision variable (Boyd/Barratt-style loop
shaping):

- ``|G(jω_b)|²/|G(0)|² = 1/2``: ω_b is *a* −3 dB crossing of the objective output;
- ``|G(j·s_k·ω_b)|²/|G(0)|² ≥ 1/2`` for s_k in (0, 1): no earlier crossing, so ω_b is the
  bandwidth (the first one, MATLAB's definition);
- resonant peak ≤ X dB: ``|G(jω_m)|²/|G(0)|² ≤ 10^((X − 0.05)/10)`` on a fixed log grid
  (3.5 % apart; the 0.05 dB back-off covers what the grid can miss between its points);
- phase margin ≥ PM: the sufficient condition ``|1 + L(jω_m)| ≥ 2·sin(PM/2)`` on the grid (at a
  gain crossover |1 + L| = 2·sin(PM/2) exactly; away from it the disk also keeps a gain margin
  of at least 1/(1 − 2 sin(PM/2))), which also keeps the closed loop from losing stability as
  IPOPT moves continuously from a stable start (a pole crossing the imaginary axis at ω needs
  1 + L(jω) = 0);
- physical usage for a pilot sine at the rotor bandwidth: spool opening, load flow and piston
  travel amplitudes ``|G_signal(jω_b)|·A`` below the hardware limits.

Every IPOPT result is re-evaluated with the exact metrics (:func:`evaluation.evaluate`) and
reported with IPOPT's own status: a failed or infeasible start is a result with its reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from swashlab.design.analysis import metrics
from swashlab.design.analysis.evaluation import Design, Evaluation, evaluate
from swashlab.design.analysis.symbolic import SymbolicDesign
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.forking import fork_map
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.optimise.base import (
    Candidates,
    Optimiser,
    OptimiserResult,
    Outcome,
    Run,
    best_feasible,
)
from swashlab.design.optimise.frequency_nlp import (
    ConstraintCallback,
    SampleConstraints,
    usage_scales,
)
from swashlab.design.optimise.screening import sobol_screen
from swashlab.design.progress import SILENT, Progress, iteration_listener
from swashlab.models import PlantParameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "IPOPT_SOLVED",
    "BandwidthProblem",
    "IpoptMultiStart",
    "IpoptResult",
    "IpoptStart",
    "IterationCallback",
    "MultiModelResult",
    "solve_bandwidth",
    "solve_multi_model",
    "start_record",
]

IPOPT_SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT's return statuses of a converged run."""

PEAK_BACKOFF_DB = 0.05
"""The grid can miss the true maximum between points by up to ~0.02 dB for the damping ratios
seen here; IPOPT's peak bound is tightened by this so the exact check holds."""
PASSBAND_FRACTIONS = np.geomspace(0.01, 0.985, 60)  # ~8 % apart: finer than a mode's dip
F_REF_HZ = 5.0  # scale of the bandwidth decision variable


@dataclass(frozen=True)
class BandwidthProblem:
    """Maximise the −3 dB bandwidth of ``output`` over ``variables`` within bounds."""

    kind: str
    structure: ControllerStructure
    params: PlantParameters
    controller: ControllerParameters
    variables: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    output: str = "x_R"
    peak_max_db: dict[str, float] = field(default_factory=dict)
    phase_margin_min_deg: float | None = None
    usage_amplitude_m: float = 0.01
    sine_spool_max_m: float | None = None
    sine_flow_max_l_per_min: float | None = None
    sine_travel_max_m: float | None = None
    grid_hz: tuple[float, ...] = tuple(np.geomspace(0.2, 50.0, 160))
    """Peak grid [Hz]: 3.5 % apart, a peak of damping ratio >= 0.02 is missed by < 0.1 dB."""
    loop_grid_hz: tuple[float, ...] = tuple(np.geomspace(0.5, 500.0, 120))
    """Grid [Hz] of the disk (phase-margin) condition on the loop broken at the valve."""

    def design(self, z: Sequence[float], sym: SymbolicDesign) -> Design:
        """The design at IPOPT's variables ``z``."""
        p, q = sym.values(z)
        return Design(self.kind, p, self.structure, q)


@dataclass(frozen=True)
class IpoptStart:
    """One IPOPT run: where it started, IPOPT's status, and the exact re-evaluation."""

    start: tuple[float, ...]
    design: tuple[float, ...]
    status: str
    success: bool
    iterations: int
    seconds: float
    bandwidth_hz: float
    evaluation: Evaluation | None
    reason: str = ""


@dataclass(frozen=True)
class IpoptResult:
    """Every start of a multi-start IPOPT run, and the time to build the problem [s]."""

    starts: tuple[IpoptStart, ...]
    build_seconds: float

    @property
    def best(self) -> IpoptStart | None:
        """The successful start of highest bandwidth, or None."""
        ok = [s for s in self.starts if s.success]
        return max(ok, key=lambda s: s.bandwidth_hz) if ok else None


def _sample_constraints(sym: SymbolicDesign, problem: BandwidthProblem, w_b, w_usage=None) -> tuple:
    """The smooth constraints of one plant sample at its crossing frequency w_b [rad/s].

    The usage limits are read at ``w_usage`` [rad/s] (default ``w_b``): the guaranteed
    bandwidth in a multi-model problem.
    """
    w_usage = w_b if w_usage is None else w_usage
    out = problem.output

    def level(output, w):
        return sym.gain_sq(output, w) / sym.dc_gain(output) ** 2

    g, lbg, ubg = [], [], []
    half = 10 ** (-3.0 / 10.0)  # −3 dB exactly (MATLAB bandwidth), not 1/2
    g.append(level(out, w_b) - half)
    lbg.append(0.0)
    ubg.append(0.0)
    for s in PASSBAND_FRACTIONS:
        g.append(level(out, s * w_b) - half)
        lbg.append(0.0)
        ubg.append(math.inf)
    grid = 2 * np.pi * np.asarray(problem.grid_hz)
    for output, peak_db in problem.peak_max_db.items():
        bound = 10 ** ((peak_db - PEAK_BACKOFF_DB) / 10)
        for w in grid:
            g.append(level(output, w) - bound)
            lbg.append(-math.inf)
            ubg.append(0.0)
    if problem.phase_margin_min_deg is not None:
        radius = 2 * math.sin(math.radians(problem.phase_margin_min_deg) / 2)
        for w in 2 * np.pi * np.asarray(problem.loop_grid_hz):
            re, im = sym.loop(w)
            g.append((1 + re) ** 2 + im**2 - radius**2)
            lbg.append(0.0)
            ubg.append(math.inf)
    amp = problem.usage_amplitude_m
    for signal, limit, scale in (
        ("x_v", problem.sine_spool_max_m, 1.0),
        ("Q_L", problem.sine_flow_max_l_per_min, M3_PER_S_TO_L_PER_MIN),
        ("x_p", problem.sine_travel_max_m, 1.0),
    ):
        if limit is not None:
            g.append(sym.gain_sq(signal, w_usage) * (amp * scale / limit) ** 2 - 1.0)
            lbg.append(-math.inf)
            ubg.append(0.0)
    return g, lbg, ubg


class IterationCallback(ca.Callback):
    """IPOPT's iteration callback: ``listener(iteration, sign × f)`` after every iteration,
    when a listener is set; it only reads the iterate. For the bandwidth NLP ``sign = -1``
    gives the crossing variable t (worst bandwidth / F_REF); a least-squares fit keeps its
    cost (``sign = 1``)."""

    def __init__(self, nx: int, ng: int, sign: float = -1.0) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.sign = sign
        self.count = 0
        self.listener: Callable[[int, float], None] | None = None
        self.construct("iterations", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.count += 1
        if self.listener is not None:
            self.listener(self.count, self.sign * float(arg[ca.nlpsol_out().index("f")]))
        return [0]


class _Formulation:
    """The NLP in x = [u (design in [0, 1]), t (worst bandwidth / F_REF), w_s per sample].

    With one sample (the nominal plant) w_1 = t; with several (multi-model, epigraph form)
    every sample has its own crossing w_s ≥ t and all constraints hold for every sample, the
    usage limits at t (``usage_at="guaranteed"``) or at each w_s (``"each_sample"``).
    """

    def __init__(
        self,
        problem: BandwidthProblem,
        samples: Sequence[PlantParameters] | None = None,
        max_iter: int = 200,
        warm_start: bool = False,
        usage_at: str = "guaranteed",
        progress: Progress = SILENT,
    ) -> None:
        started = time.perf_counter()
        self.problem = problem
        samples = list(samples) if samples else [problem.params]
        # the design's parameter sets (values only: the constraints are numpy, see below)
        self.sym = SymbolicDesign(
            problem.kind, problem.structure, problem.variables, problem.params, problem.controller
        )
        lo, hi = np.asarray(problem.low, float), np.asarray(problem.high, float)
        self.lo, self.hi = lo, hi
        n_z, n = len(problem.variables), len(samples)
        scales = usage_scales(problem)
        # one compiled matrix function per (model, structure, variables), shared by every
        # start, sample and exchange round; the levels and their Jacobian are batched solves
        self.parts = [SampleConstraints(problem, p, scales, PEAK_BACKOFF_DB) for p in samples]
        lbg, ubg = [], []
        for part in self.parts:
            lo_i, hi_i = part.bounds(PASSBAND_FRACTIONS)
            lbg += lo_i
            ubg += hi_i
            if n > 1:
                lbg.append(0.0)
                ubg.append(math.inf)
        n_x = n_z + 1 + (n if n > 1 else 0)
        w_scale = 2 * np.pi * F_REF_HZ
        span = hi - lo

        def constraints(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            z = lo + x[:n_z] * span
            values, rows = [], []
            for i, part in enumerate(self.parts):
                c = n_z if n == 1 else n_z + 1 + i  # this sample's crossing variable
                usage = n_z if usage_at == "guaranteed" else c
                g, dz, dwb, dwu = part.evaluate(
                    z, w_scale * x[c], w_scale * x[usage], PASSBAND_FRACTIONS
                )
                jac = np.zeros((g.size, n_x))
                jac[:, :n_z] = dz * span
                jac[:, c] += dwb * w_scale
                jac[:, usage] += dwu * w_scale
                values.append(g)
                rows.append(jac)
                if n > 1:  # w_s >= t
                    values.append(np.array([x[c] - x[n_z]]))
                    extra = np.zeros((1, n_x))
                    extra[0, c], extra[0, n_z] = 1.0, -1.0
                    rows.append(extra)
            return np.concatenate(values), np.vstack(rows)

        self.constraints = ConstraintCallback("bandwidth_g", constraints, n_x, len(lbg))
        x = ca.MX.sym("x", n_x)
        nlp = {"x": x, "f": -x[n_z], "g": self.constraints(x)}
        self.iterations = IterationCallback(x.size1(), nlp["g"].size1())
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-8,
            "ipopt.acceptable_tol": 1e-6,
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.max_iter": int(max_iter),
            "iteration_callback": self.iterations,
        }
        if warm_start:  # start near a solution: a small barrier keeps the active set
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.mu_init": 1e-5,
                    "ipopt.warm_start_bound_push": 1e-8,
                    "ipopt.warm_start_mult_bound_push": 1e-8,
                }
            )
        self.n_samples = n
        progress.note(
            f"ipopt: {nlp['g'].size1()} constraints built in {time.perf_counter() - started:.1f} s;"
            " creating the solver"
        )
        self.solver = ca.nlpsol("bandwidth", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.build_seconds = time.perf_counter() - started

    def run(self, u0: np.ndarray, w0: Sequence[float]) -> tuple[np.ndarray, float, dict]:
        """Solve from design u0 and crossing guesses w0 (bandwidths / F_REF, one per sample)."""
        w0 = np.asarray(w0, float)
        extra = [] if self.n_samples == 1 else list(w0)
        x0 = np.r_[u0, w0.min(), extra]
        n_w = 1 + len(extra)
        lbx = np.r_[np.zeros(len(u0)), np.full(n_w, 0.01)]
        ubx = np.r_[np.ones(len(u0)), np.full(n_w, 40.0)]
        self.iterations.count = 0
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        stats = self.solver.stats()
        x = np.array(sol["x"]).ravel()
        return x[: len(u0)], float(x[len(u0)]), stats


@one_blas_thread
def solve_bandwidth(
    problem: BandwidthProblem,
    *,
    starts: Sequence[Sequence[float]] = (),
    n_random: int = 4,
    seed: int = 0,
    max_iter: int = 200,
    warm_start: bool = False,
    progress: Progress = SILENT,
) -> IpoptResult:
    """Multi-start IPOPT: the given starts (design values) plus ``n_random`` Sobol points.

    ``warm_start=True`` tells IPOPT the starts are near a solution (small initial barrier),
    which is what re-solving after a small change (a gain table's next point) needs.
    ``progress`` hears start i of n, each iteration's crossing, and each start's outcome.
    """
    form = _Formulation(problem, max_iter=max_iter, warm_start=warm_start, progress=progress)
    lo, hi = form.lo, form.hi
    points = [np.clip((np.asarray(s, float) - lo) / (hi - lo), 0, 1) for s in starts]
    if n_random:
        from scipy.stats import qmc  # here: scipy.stats costs ~1 s to import

        sobol = qmc.Sobol(len(lo), scramble=True, seed=seed)
        points += list(sobol.random(2 ** math.ceil(math.log2(n_random)))[:n_random])
    progress.phase("ipopt", len(points), "starts")
    total = len(points)

    def one(item: tuple[int, np.ndarray]) -> IpoptStart:
        number, u0 = item
        return _solve_start(form, problem, number, total, u0, progress)

    # the starts are independent: each next one in a forked child (its progress lines go to the
    # same stream, stamped on the same clock), each start's result the same
    results = fork_map(one, list(enumerate(points, start=1)))
    return IpoptResult(tuple(results), form.build_seconds)


def _solve_start(
    form: _Formulation,
    problem: BandwidthProblem,
    number: int,
    total: int,
    u0: np.ndarray,
    progress: Progress,
) -> IpoptStart:
    """IPOPT from ``u0`` (the design in [0, 1]), start ``number`` of ``total``, with the exact
    check of its end point."""
    form.iterations.listener = iteration_listener(
        progress, number - 1, "bandwidth", scale=F_REF_HZ, start=f"{number} of {total}"
    )
    lo, hi = form.lo, form.hi
    z0 = lo + u0 * (hi - lo)
    bw0 = _start_bandwidth_hz(problem.design(z0, form.sym), problem.output)
    if not math.isfinite(bw0):
        progress.note(f"ipopt start {number} of {total}: unstable, skipped")
        return IpoptStart(
            tuple(z0),
            tuple(z0),
            "unstable start",
            False,
            0,
            0.0,
            math.nan,
            None,
            "the start is unstable; skipped",
        )
    t0 = bw0 / F_REF_HZ
    started = time.perf_counter()
    u, t, stats = form.run(np.asarray(u0), [t0])
    seconds = time.perf_counter() - started
    z = lo + np.clip(u, 0.0, 1.0) * (hi - lo)  # IPOPT relaxes bounds by ~1e-8
    exact = evaluate(problem.design(z, form.sym))
    status = str(stats.get("return_status", "unknown"))
    solved = status in IPOPT_SOLVED
    reason = ""
    bw = math.nan
    if not exact.stable:
        reason = "the IPOPT point is unstable in the exact check"
    else:
        bw = exact.channels[problem.output].bandwidth_hz
        if abs(bw - t * F_REF_HZ) > 1e-3 * bw:
            reason = (
                f"exact bandwidth {bw:.4g} Hz differs from IPOPT's crossing "
                f"{t * F_REF_HZ:.4g} Hz (another crossing between grid points)"
            )
    success = solved and not reason
    if not solved and not reason:
        reason = f"IPOPT: {status}"
    progress.note(
        f"ipopt start {number} of {total}: {status}, "
        f"{int(stats.get('iter_count', 0))} iterations, {seconds:.1f} s, "
        f"bandwidth {bw:.4g} Hz" + (f" ({reason})" if reason else "")
    )
    return IpoptStart(
        tuple(z0),
        tuple(z),
        status,
        success,
        int(stats.get("iter_count", 0)),
        seconds,
        bw,
        exact,
        reason,
    )


def _start_bandwidth_hz(design: Design, output: str) -> float:
    """The start's exact bandwidth [Hz] (nan when unstable): the number ``evaluate`` gives as
    ``channels[output].bandwidth_hz``, without the metrics a start does not need."""
    ss = design.state_space()
    if not metrics.is_stable(ss.A):
        return math.nan
    return metrics.bandwidth_hz(*ss.channel(output, "x_i"))


@dataclass(frozen=True)
class MultiModelResult:
    """One multi-model IPOPT run: the design, IPOPT's status, its worst-case crossing."""

    design: tuple[float, ...]
    status: str
    success: bool
    iterations: int
    seconds: float
    worst_bandwidth_hz: float
    build_seconds: float


@one_blas_thread
def solve_multi_model(
    problem: BandwidthProblem,
    samples: Sequence[PlantParameters],
    start: Sequence[float],
    start_bandwidths_hz: Sequence[float],
    *,
    max_iter: int = 200,
    usage_at: str = "guaranteed",
    on_iteration: Callable[[int, float], None] | None = None,
    progress: Progress = SILENT,
) -> MultiModelResult:
    """Maximise the worst-case bandwidth over ``samples`` (epigraph form), from ``start``.

    Every constraint of ``problem`` holds for every sample (the usage limits at the guaranteed
    bandwidth, or at each sample's own with ``usage_at="each_sample"``); the caller re-checks
    the result on the full sample set (the exchange loop of :mod:`swashlab.design.optimise.robust`).
    ``on_iteration(iteration, worst_bandwidth_hz)`` is called after every IPOPT iteration;
    ``progress`` hears the problem's construction.
    """
    form = _Formulation(problem, samples, max_iter=max_iter, usage_at=usage_at, progress=progress)
    if on_iteration is not None:
        form.iterations.listener = lambda k, t: on_iteration(k, t * F_REF_HZ)
    lo, hi = form.lo, form.hi
    u0 = np.clip((np.asarray(start, float) - lo) / (hi - lo), 0.0, 1.0)
    started = time.perf_counter()
    u, t, stats = form.run(u0, np.asarray(start_bandwidths_hz) / F_REF_HZ)
    status = str(stats.get("return_status", "unknown"))
    return MultiModelResult(
        design=tuple(lo + np.clip(u, 0.0, 1.0) * (hi - lo)),
        status=status,
        success=status in IPOPT_SOLVED,
        iterations=int(stats.get("iter_count", 0)),
        seconds=time.perf_counter() - started,
        worst_bandwidth_hz=t * F_REF_HZ,
        build_seconds=form.build_seconds,
    )


def start_record(variables: Sequence[str], start: IpoptStart) -> dict:
    """One IPOPT start as a lab-record entry."""
    return {
        "start": dict(zip(variables, start.start, strict=True)),
        "design": dict(zip(variables, start.design, strict=True)),
        "status": start.status,
        "success": start.success,
        "iterations": start.iterations,
        "seconds": start.seconds,
        "bandwidth_hz": start.bandwidth_hz,
        "reason": start.reason,
    }


class IpoptMultiStart(Optimiser):
    """``ipopt``: multi-start IPOPT on the problem's smooth form.

    Half the start budget (rounded up) goes to the problem's starts, the rest to the best points
    of a batched Sobol screen (:func:`~swashlab.design.optimise.search.screen`). The candidates
    are the end points stable in the exact check, highest bandwidth first.
    """

    def solve(self, run: Run) -> OptimiserResult:
        started = time.perf_counter()
        given, screen_record = self.plan(run)
        result = solve_bandwidth(
            run.problem.smooth,
            starts=given,
            n_random=0,
            seed=run.seed,
            max_iter=run.budget.max_iter,
            progress=run.progress,
        )
        stable = [s.evaluation is not None and s.evaluation.stable for s in result.starts]
        return self.result(run, result.starts, stable, result.build_seconds, screen_record, started)

    def plan(self, run: Run) -> tuple[list[list[float]], dict | None]:
        """The starts (design values, in order) and the screen's record (None: no screen):
        what :meth:`solve` runs, and what workers share as tasks
        (:mod:`~swashlab.design.optimise.tasks`)."""
        problem, budget, seed = run.problem, run.budget, run.seed
        if problem.smooth is None:
            raise ValueError("ipopt needs the problem's smooth form")
        given = [list(s) for s in problem.starts[: (budget.starts + 1) // 2]]
        screened = budget.starts - len(given)
        if screened > 0:
            run.progress.note(f"ipopt: screening Sobol points for {screened} more starts")
        screen_record = None
        if screened > 0:
            found = sobol_screen(problem, seed)
            given += found.best(screened)
            sign = 1.0 if problem.objectives[0].direction == "maximize" else -1.0
            screen_record = found.record(sign)
        return given, screen_record

    def result(
        self,
        run: Run,
        starts: Sequence[IpoptStart],
        stable: Sequence[bool],
        build_seconds: float,
        screen_record: dict | None,
        started: float,
    ) -> OptimiserResult:
        """The run's result from every start's outcome (``stable``: its end point is stable in
        the exact check), in the order :meth:`plan` gave the starts."""
        problem = run.problem
        result = IpoptResult(tuple(starts), build_seconds)
        record = {
            "method": "ipopt",
            "build_seconds": result.build_seconds,
            "starts": [start_record(problem.names, s) for s in result.starts],
        }
        if screen_record is not None:
            record["screen"] = screen_record
        ok = sorted(
            (s for s, keep in zip(result.starts, stable, strict=True) if keep),
            key=lambda s: -s.bandwidth_hz if math.isfinite(s.bandwidth_hz) else math.inf,
        )
        run.progress.step(len(result.starts))
        designs = tuple(tuple(s.design) for s in ok)
        solved = result.best
        if solved is not None:
            outcome = Outcome.CONVERGED
            count = sum(s.success for s in result.starts)
            text = f"{solved.status} ({count} of {len(result.starts)} starts)"
        else:
            limited = any(s.status == "Maximum_Iterations_Exceeded" for s in result.starts)
            outcome = Outcome.BUDGET_EXHAUSTED if limited else Outcome.FAILED
            reasons = dict.fromkeys(s.reason or s.status for s in result.starts)
            text = "no start succeeded: " + "; ".join(reasons)
        return OptimiserResult(
            candidates=(Candidates("ipopt", designs),),
            best=best_feasible(problem, designs),
            outcome=outcome,
            solver_status=text,
            resumed=False,
            seconds=time.perf_counter() - started,
            record={"ipopt": record},
        )
