"""Which bench test to run next: greedy D-optimal sine tests from the current fit's information.

The Fisher information of the fitted θ is ``JᵀJ/s²`` (weighted residuals, the fit's residual
variance). A sine test at frequency f adds the two rows (amplitude, phase) of the weighted
Jacobian at f; the test that most increases log det of the information is taken, then the next
given that one, K times (greedy D-optimal design, as Pyomo.DoE, casiopeia and mopeds do for
other fields). The predicted 95 % intervals after each test use the normal quantile 1.96 and
assume the new test has the same σ as the fitted ones. On the linear model a sine's information
does not depend on its amplitude; the amplitude stated is the rig's (≤ the stroke limit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swashlab.design.identify.fit import BodeProblem, FitResult, pack

__all__ = ["ProposedTest", "next_tests"]


@dataclass(frozen=True)
class ProposedTest:
    """One proposed sine test and the 95 % intervals predicted once it is added."""

    frequency_hz: float
    amplitude_m: float
    log_det_gain: float
    intervals: dict[str, tuple[float, float]]


def next_tests(
    fit: FitResult,
    count: int,
    frequency_range_hz: tuple[float, float],
    amplitude_m: float,
    sigma_amplitude_db: float,
    sigma_phase_deg: float,
    grid: int = 60,
) -> list[ProposedTest]:
    """The ``count`` sine tests (greedy D-optimal on a log grid within the rig's range)."""
    structure = fit.structure
    frequencies = np.geomspace(*frequency_range_hz, grid)
    problem = BodeProblem(structure, frequencies)
    zeros = np.zeros(grid)
    jac = problem.jacobian(fit.theta, pack(zeros, zeros, sigma_amplitude_db, sigma_phase_deg))
    s2 = fit.s2 if np.isfinite(fit.s2) and fit.s2 > 0 else 1.0
    rows = [np.vstack([jac[i], jac[grid + i]]) for i in range(grid)]
    current = fit.jtj / s2
    chosen: list[ProposedTest] = []
    for _ in range(count):
        base = np.linalg.slogdet(current)[1]
        gains = [np.linalg.slogdet(current + r.T @ r / s2)[1] - base for r in rows]
        best = int(np.argmax(gains))
        current = current + rows[best].T @ rows[best] / s2
        cov = np.linalg.inv(current)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        intervals = {}
        for p, t, sd in zip(structure.free, fit.theta, std, strict=True):
            low, high = p.from_theta(t - 1.96 * sd), p.from_theta(t + 1.96 * sd)
            intervals[p.name] = (min(low, high), max(low, high))
        chosen.append(ProposedTest(float(frequencies[best]), amplitude_m, gains[best], intervals))
    return chosen
