"""Weighted least squares on Bode points with CasADi + IPOPT: fit, uncertainty, identifiability.

The residuals are ``(model − measured)/σ`` of the amplitude [dB] and the phase lag [deg] of
every fitted point; the fitted variables θ are the log (or scaled) free parameters. IPOPT
minimises ½‖r(θ)‖² with exact derivatives from several starts (the first at the start values,
the others uniform in the θ box, seeded). At the optimum:

- covariance ``s²·(JᵀJ)⁻¹`` (Gauss–Newton) with ``s² = RSS/(n − k)``, 95 % intervals from
  Student's t with n − k degrees of freedom, mapped through exp for log parameters;
- identifiability from the singular values of J: a condition number above
  :data:`CONDITION_LIMIT` (or more parameters than residuals) is an :class:`Unidentifiable`
  error naming the parameters of the weakest direction — never a silent fit;
- AIC = n·ln(RSS/n) + 2k and BIC = n·ln(RSS/n) + k·ln(n) (Gaussian errors, scale unknown).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
from scipy.special import stdtrit

from swashlab.design.identify.response import Structure
from swashlab.design.progress import SILENT, Progress
from swashlab.models.errors import BadInput

__all__ = [
    "CONDITION_LIMIT",
    "BodeProblem",
    "FitResult",
    "Unidentifiable",
    "pack",
    "start_line",
]

CONDITION_LIMIT = 1e6
"""Largest accepted condition number of the weighted Jacobian in θ (1e6: a direction a million
times less determined than the best one has an interval that says nothing)."""


class Unidentifiable(BadInput):
    """More free parameters than the data can identify; the message names them."""


@dataclass(frozen=True)
class FitResult:
    """One structure's fit: values, uncertainty, information criteria, IPOPT's status."""

    structure: Structure
    theta: np.ndarray
    values: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    std_theta: np.ndarray
    covariance_theta: np.ndarray
    correlation: np.ndarray
    residuals: np.ndarray  # weighted, amplitudes then phases
    jtj: np.ndarray  # JᵀJ of the weighted residuals (Gauss–Newton Hessian)
    rss: float
    n: int
    k: int
    aic: float
    bic: float
    condition: float
    rank: int
    status: str
    starts: int
    starts_at_best: int
    start_statuses: tuple[str, ...] = field(default=())

    @property
    def s2(self) -> float:
        return self.rss / (self.n - self.k) if self.n > self.k else float("nan")


def start_line(
    label: str, i: int, n: int, status: str, iterations: int, cost: float, seconds: float
) -> str:
    """The progress line of one IPOPT start of candidate ``label``: i of n, its status,
    iterations, cost (IPOPT's objective; ½ the weighted residual sum of squares of a Bode
    fit) and time [s]."""
    return (
        f"identify {label}: ipopt start {i} of {n}: {status}, {iterations} iterations, "
        f"cost {cost:.6g} ({seconds:.1f} s)"
    )


@dataclass(eq=False)
class BodeProblem:
    """The least-squares problem of a structure on fixed frequencies; data are parameters."""

    structure: Structure
    frequency_hz: np.ndarray

    @cached_property
    def _functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        k = len(self.structure.free)
        m = self.frequency_hz.size
        theta = ca.SX.sym("theta", k)
        data = ca.SX.sym("data", 4 * m)  # amplitudes, lags, σ_A, σ_φ
        bode = self.structure.function.map(m)(theta, ca.DM(2 * np.pi * self.frequency_hz).T)
        amp, lag = bode[0, :].T, bode[1, :].T
        r = ca.vertcat(
            (amp - data[:m]) / data[2 * m : 3 * m], (lag - data[m : 2 * m]) / data[3 * m :]
        )
        residual = ca.Function("residual", [theta, data], [r])
        jac = ca.Function("jacobian", [theta, data], [ca.jacobian(r, theta)])
        objective = 0.5 * ca.sumsqr(r)
        gradient = ca.Function(
            "gradient", [theta, data], [objective, ca.gradient(objective, theta)]
        )
        return residual, jac, gradient

    @cached_property
    def solver(self) -> ca.Function:
        k = len(self.structure.free)
        theta = ca.SX.sym("theta", k)
        data = ca.SX.sym("data", 4 * self.frequency_hz.size)
        r = self.residual_function(theta, data)
        nlp = {"x": theta, "p": data, "f": 0.5 * ca.sumsqr(r)}
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-12,
            "ipopt.max_iter": 300,
        }
        return ca.nlpsol("identify", "ipopt", nlp, options)

    @property
    def residual_function(self) -> ca.Function:
        return self._functions[0]

    def residual(self, theta: Sequence[float], data: np.ndarray) -> np.ndarray:
        return np.array(self._functions[0](theta, data)).ravel()

    def jacobian(self, theta: Sequence[float], data: np.ndarray) -> np.ndarray:
        return np.array(self._functions[1](theta, data))

    def objective_and_gradient(self, theta: Sequence[float], data: np.ndarray) -> tuple:
        f, g = self._functions[2](theta, data)
        return float(f), np.array(g).ravel()

    def check_identifiable(self, theta: np.ndarray, data: np.ndarray) -> tuple[float, int]:
        """(condition number, rank) of J; :class:`Unidentifiable` naming the weak parameters."""
        names = self.structure.names
        n = 2 * self.frequency_hz.size
        if len(names) > n:
            raise Unidentifiable(
                f"{self.structure.label}: {len(names)} free parameters ({', '.join(names)}) "
                f"for {n} data values; free at most {n}"
            )
        jac = self.jacobian(theta, data)
        _, singular, vt = np.linalg.svd(jac, full_matrices=False)
        condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
        rank = int(np.sum(singular > singular[0] * 1e-10)) if singular[0] > 0 else 0
        if not condition <= CONDITION_LIMIT:
            weak = vt[-1]
            order = np.argsort(-np.abs(weak))
            named = [names[i] for i in order if abs(weak[i]) > 0.2]
            raise Unidentifiable(
                f"{self.structure.label}: parameters {', '.join(named)} are not identifiable "
                f"from these data together (Jacobian condition {condition:.3g} > "
                f"{CONDITION_LIMIT:.0e}, rank {rank} of {len(names)}); fix one of them"
            )
        return condition, rank

    def fit(
        self,
        data: np.ndarray,
        *,
        starts: int = 4,
        seed: int = 0,
        progress: Progress = SILENT,
    ) -> FitResult:
        """Fit from ``starts`` starts; the best objective wins. ``data`` packs the measured
        amplitudes [dB], lags [deg] and their σ (see :func:`pack`). ``progress`` hears one
        line per start: its IPOPT status, iterations and cost."""
        structure = self.structure
        lo, hi = structure.theta_bounds()
        theta0 = np.clip(structure.theta0(), lo, hi)
        self.check_identifiable(theta0, data)
        rng = np.random.default_rng(seed)
        guesses = [theta0] + [rng.uniform(lo, hi) for _ in range(max(starts, 1) - 1)]
        results = []
        for i, guess in enumerate(guesses, start=1):
            began = time.perf_counter()
            sol = self.solver(x0=guess, p=data, lbx=lo, ubx=hi)
            stats = self.solver.stats()
            status = stats["return_status"]
            results.append((float(sol["f"]), np.array(sol["x"]).ravel(), status))
            progress.note(
                start_line(
                    structure.label,
                    i,
                    len(guesses),
                    status,
                    int(stats["iter_count"]),
                    float(sol["f"]),
                    time.perf_counter() - began,
                )
            )
        best_f, theta, status = min(results, key=lambda r: r[0])
        at_best = sum(1 for f, _, _ in results if f <= best_f * (1 + 1e-6) + 1e-12)
        condition, rank = self.check_identifiable(theta, data)
        return self._statistics(theta, data, status, results, at_best, condition, rank)

    def _statistics(self, theta, data, status, results, at_best, condition, rank) -> FitResult:
        structure = self.structure
        r = self.residual(theta, data)
        jac = self.jacobian(theta, data)
        n, k = r.size, theta.size
        rss = float(r @ r)
        s2 = rss / (n - k) if n > k else float("nan")
        cov = s2 * np.linalg.pinv(jac.T @ jac)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(std, std)
        quantile = float(stdtrit(n - k, 0.975)) if n > k else float("inf")
        intervals = {}
        for p, t, sd in zip(structure.free, theta, std, strict=True):
            low, high = p.from_theta(t - quantile * sd), p.from_theta(t + quantile * sd)
            intervals[p.name] = (min(low, high), max(low, high))
        log_term = n * np.log(max(rss, 1e-300) / n)
        return FitResult(
            structure=structure,
            theta=theta,
            values=structure.values(theta),
            intervals=intervals,
            std_theta=std,
            covariance_theta=cov,
            correlation=corr,
            residuals=r,
            jtj=jac.T @ jac,
            rss=rss,
            n=n,
            k=k,
            aic=float(log_term + 2 * k),
            bic=float(log_term + k * np.log(n)),
            condition=condition,
            rank=rank,
            status=status,
            starts=len(results),
            starts_at_best=at_best,
            start_statuses=tuple(s for _, _, s in results),
        )


def pack(
    amplitude_db: np.ndarray,
    phase_lag_deg: np.ndarray,
    sigma_amplitude_db: np.ndarray | float,
    sigma_phase_deg: np.ndarray | float,
) -> np.ndarray:
    """The data vector of :class:`BodeProblem`: amplitudes, lags, their σ (broadcast)."""
    m = np.asarray(amplitude_db).size
    return np.concatenate(
        [
            np.asarray(amplitude_db, float),
            np.asarray(phase_lag_deg, float),
            np.broadcast_to(np.asarray(sigma_amplitude_db, float), (m,)),
            np.broadcast_to(np.asarray(sigma_phase_deg, float), (m,)),
        ]
    )
