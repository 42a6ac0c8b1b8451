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
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.stats import qmc

from swashlab.design.analysis.evaluation import Design, Evaluation, evaluate
from swashlab.design.analysis.symbolic import SymbolicDesign
from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.optimise.base import (
    Candidates,
    Optimiser,
    OptimiserResult,
    Outcome,
    Run,
    best_feasible,
)
from swashlab.design.optimise.search import screen
from swashlab.models import PlantParameters
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = [
    "IPOPT_SOLVED",
    "BandwidthProblem",
    "IpoptMultiStart",
    "IpoptResult",
    "IpoptStart",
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
    ) -> None:
        started = time.perf_counter()
        self.problem = problem
        samples = list(samples) if samples else [problem.params]
        self.syms = [
            SymbolicDesign(
                problem.kind, problem.structure, problem.variables, p, problem.controller
            )
            for p in samples
        ]
        self.sym = self.syms[0]
        lo, hi = np.asarray(problem.low, float), np.asarray(problem.high, float)
        self.lo, self.hi = lo, hi
        u = ca.MX.sym("u", len(problem.variables))
        t = ca.MX.sym("t")
        n = len(self.syms)
        w = ca.MX.sym("w", n) if n > 1 else None
        z = lo + u * (hi - lo)
        g, lbg, ubg = [], [], []
        for i, sym in enumerate(self.syms):
            crossing = t if w is None else w[i]
            w_sym, t_sym = ca.MX.sym("w_s"), ca.MX.sym("t")
            usage_w = t_sym if usage_at == "guaranteed" else w_sym
            gi, lo_i, hi_i = _sample_constraints(
                sym, problem, 2 * np.pi * F_REF_HZ * w_sym, 2 * np.pi * F_REF_HZ * usage_w
            )
            g_fun = ca.Function(f"g{i}", [sym.z, w_sym, t_sym], [ca.vertcat(*gi)])
            g.append(g_fun(z, crossing, t))
            lbg += lo_i
            ubg += hi_i
            if w is not None:
                g.append(w[i] - t)
                lbg.append(0.0)
                ubg.append(math.inf)
        x = ca.vertcat(u, t) if w is None else ca.vertcat(u, t, w)
        nlp = {"x": x, "f": -t, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-8,
            "ipopt.acceptable_tol": 1e-6,
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.max_iter": int(max_iter),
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
) -> IpoptResult:
    """Multi-start IPOPT: the given starts (design values) plus ``n_random`` Sobol points.

    ``warm_start=True`` tells IPOPT the starts are near a solution (small initial barrier),
    which is what re-solving after a small change (a gain table's next point) needs.
    """
    form = _Formulation(problem, max_iter=max_iter, warm_start=warm_start)
    lo, hi = form.lo, form.hi
    points = [np.clip((np.asarray(s, float) - lo) / (hi - lo), 0, 1) for s in starts]
    if n_random:
        sobol = qmc.Sobol(len(lo), scramble=True, seed=seed)
        points += list(sobol.random(2 ** math.ceil(math.log2(n_random)))[:n_random])
    results = []
    for u0 in points:
        z0 = lo + u0 * (hi - lo)
        design0 = problem.design(z0, form.sym)
        exact0 = evaluate(design0)
        if not exact0.stable or not math.isfinite(exact0.channels[problem.output].bandwidth_hz):
            results.append(
                IpoptStart(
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
            )
            continue
        t0 = exact0.channels[problem.output].bandwidth_hz / F_REF_HZ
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
        results.append(
            IpoptStart(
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
        )
    return IpoptResult(tuple(results), form.build_seconds)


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
) -> MultiModelResult:
    """Maximise the worst-case bandwidth over ``samples`` (epigraph form), from ``start``.

    Every constraint of ``problem`` holds for every sample (the usage limits at the guaranteed
    bandwidth, or at each sample's own with ``usage_at="each_sample"``); the caller re-checks
    the result on the full sample set (the exchange loop of :mod:`swashlab.design.optimise.robust`).
    """
    form = _Formulation(problem, samples, max_iter=max_iter, usage_at=usage_at)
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
        problem, budget, seed = run.problem, run.budget, run.seed
        if problem.smooth is None:
            raise ValueError("ipopt needs the problem's smooth form")
        started = time.perf_counter()
        given = [list(s) for s in problem.starts[: (budget.starts + 1) // 2]]
        given += screen(problem, budget.starts - len(given), seed)
        result = solve_bandwidth(
            problem.smooth, starts=given, n_random=0, seed=seed, max_iter=budget.max_iter
        )
        record = {
            "method": "ipopt",
            "build_seconds": result.build_seconds,
            "starts": [start_record(problem.names, s) for s in result.starts],
        }
        ok = sorted(
            (s for s in result.starts if s.evaluation is not None and s.evaluation.stable),
            key=lambda s: -s.bandwidth_hz if math.isfinite(s.bandwidth_hz) else math.inf,
        )
        if run.progress:
            run.progress(len(result.starts), len(result.starts), None)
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
