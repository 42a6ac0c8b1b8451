"""Which bench test to run next: greedy D-optimal sine and step tests from the fit's information.

The Fisher information of the fitted θ is ``JᵀJ/s²`` (weighted residuals, the fit's residual
variance). A sine test at frequency f adds the two rows (amplitude, phase) of the weighted
Jacobian at f; the test that most increases log det of the information is taken, then the next
given that one, K times (greedy D-optimal design, as Pyomo.DoE, casiopeia and mopeds do for
other fields). The predicted 95 % intervals after each test use the normal quantile 1.96 and
assume the new test has the same σ as the fitted ones. On the linear model a sine's information
does not depend on its amplitude; the amplitude stated is the rig's (≤ the stroke limit).

A step test (the pilot input stepped by the rig's amplitude from rest, x_p logged for a given
duration at a given rate with position noise σ_x) adds JᵀJ/σ_x², J = dx_p/dθ of the linear
model's step response with the structure's additions (the delay as a Padé approximant), exact
forward sensitivities (:class:`~swashlab.design.identify.time_domain.TimeProblem`). Its
information grows with the amplitude squared, so the largest step the rig allows is proposed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swashlab.design.identify.fit import BodeProblem, FitResult, pack
from swashlab.design.identify.time_domain import TimeProblem

__all__ = ["ProposedTest", "StepTest", "next_tests", "step_information"]


@dataclass(frozen=True)
class ProposedTest:
    """One proposed test (a sine at ``frequency_hz``, or a step: ``kind`` "step",
    ``frequency_hz`` 0) and the 95 % intervals predicted once it is added."""

    frequency_hz: float
    amplitude_m: float
    log_det_gain: float
    intervals: dict[str, tuple[float, float]]
    kind: str = "sine"

    @property
    def label(self) -> str:
        if self.kind == "step":
            return f"step {100 * self.amplitude_m:.1f} cm"
        return f"sine {self.frequency_hz:.3f} Hz, ±{100 * self.amplitude_m:.1f} cm"


@dataclass(frozen=True)
class StepTest:
    """A step test the rig can run: duration [s], logging rate [Hz], position noise σ [m]."""

    duration_s: float = 1.0
    rate_hz: float = 1000.0
    sigma_position_m: float = 1e-5


def step_information(fit: FitResult, amplitude_m: float, step: StepTest) -> np.ndarray:
    """Fisher information JᵀJ/σ² (in θ) of one step test on the fitted linear model."""
    structure = fit.structure
    interval = 50
    samples = 1 + interval * max(1, round(step.duration_s * step.rate_hz / interval))
    problem = TimeProblem(
        structure.kind,
        "linear",
        structure.base,
        structure.free,
        1.0 / step.rate_hz,
        samples,
        interval,
        additions=structure.additions,
        compiled=False,
    )
    lo = np.array([p.theta_bounds()[0] for p in problem.free])
    hi = np.array([p.theta_bounds()[1] for p in problem.free])
    x_i = np.full(samples, amplitude_m)
    x_i[0] = 0.0
    _, jac = problem.sensitivities(np.clip(fit.theta, lo, hi), x_i, np.zeros(samples))
    jac = jac / step.sigma_position_m
    return jac.T @ jac


def next_tests(
    fit: FitResult,
    count: int,
    frequency_range_hz: tuple[float, float],
    amplitude_m: float,
    sigma_amplitude_db: float,
    sigma_phase_deg: float,
    grid: int = 60,
    step: StepTest | None = None,
) -> list[ProposedTest]:
    """The ``count`` tests (greedy D-optimal over sines on a log grid within the rig's range
    and, with ``step``, a step of ``amplitude_m``)."""
    structure = fit.structure
    frequencies = np.geomspace(*frequency_range_hz, grid)
    problem = BodeProblem(structure, frequencies)
    zeros = np.zeros(grid)
    jac = problem.jacobian(fit.theta, pack(zeros, zeros, sigma_amplitude_db, sigma_phase_deg))
    s2 = fit.s2 if np.isfinite(fit.s2) and fit.s2 > 0 else 1.0
    rows = [np.vstack([jac[i], jac[grid + i]]) for i in range(grid)]
    added = [r.T @ r / s2 for r in rows]
    if step is not None:
        added.append(step_information(fit, amplitude_m, step))
    current = fit.jtj / s2
    chosen: list[ProposedTest] = []
    for _ in range(count):
        base = np.linalg.slogdet(current)[1]
        gains = [np.linalg.slogdet(current + a)[1] - base for a in added]
        best = int(np.argmax(gains))
        current = current + added[best]
        cov = np.linalg.inv(current)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        intervals = {}
        for p, t, sd in zip(structure.free, fit.theta, std, strict=True):
            low, high = p.from_theta(t - 1.96 * sd), p.from_theta(t + 1.96 * sd)
            intervals[p.name] = (min(low, high), max(low, high))
        if best == grid:
            chosen.append(ProposedTest(0.0, amplitude_m, gains[best], intervals, "step"))
        else:
            frequency = float(frequencies[best])
            chosen.append(ProposedTest(frequency, amplitude_m, gains[best], intervals))
    return chosen
