"""The evaluator contract: every evaluator on the same seeded designs and plants agrees.

In the manner of optuna's storage tests: one suite, parametrised over the back ends of
:class:`swashlab.design.analysis.contract.Evaluator` (the exact one-at-a-time path, the batched
evaluator, the sweep's fast engine). A new back end is added to ``BACKENDS`` and must pass.
The reference is :class:`ExactEvaluator` (brentq on exact responses, Hamiltonian crossings);
the batched engines use certified modal algorithms, so agreement is a real cross-check.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.contract import CONTRACT_RTOL, Evaluator, ExactEvaluator
from swashlab.design.analysis.evaluation import Design
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.robustness.sweep import SweepEvaluator
from swashlab.models import thesis

# plant kind, structure, variables (plant and controller parameters), box, an unstable row
PLANTS = {
    "2mass": (
        ControllerStructure(sca="P", rotor_velocity_feedback=True, pressure_feedback=True),
        ("layshaft_ratio", "sca_kp", "rotor_velocity_gain", "rotor_stiffness"),
        [0.05, 0.0, -0.1, 0.8e4],
        [0.4, 3.0, 0.1, 2.0e4],
        {},
    ),
    "3mass": (
        ControllerStructure(sca="PI", feedback_actuator="servo"),
        ("layshaft_ratio", "sca_kp", "sca_ki", "f2_f1", "blade_mass"),
        [0.05, 0.0, 0.2, 0.0, 5.0],
        [0.4, 3.0, 30.0, 1.5, 15.0],
        {"f2_f1": 3.0},  # a fast feedback actuator destabilises the servo loop
    ),
}
SAMPLES = 12

BACKENDS: dict[str, Callable[[Design, tuple[str, ...]], Evaluator]] = {
    "exact": lambda d, v: ExactEvaluator(d, v),
    "batch": lambda d, v: BatchEvaluator(d.kind, d.structure, d.params, d.controller, v),
    "sweep": lambda d, v: SweepEvaluator(
        d, v, channels=("x_p", "x_R"), phase=("x_p", "x_R"), compile=False
    ),
}
# where the maths differs from the exact path (see Evaluator's docstring): absolute degrees for
# the phase read off an unwrapped grid, relative for the phase margin found on the closed loop
PHASE_ATOL_DEG = 1e-8
MARGIN_RTOL = 1e-8
# metrics an unstable sample still has
DEFINED_WHEN_UNSTABLE = ("stable", "max_real_pole", "dc_gain")


def _problem(kind: str) -> tuple[Design, tuple[str, ...], np.ndarray]:
    structure, names, low, high, unstable = PLANTS[kind]
    rng = np.random.default_rng(20 + len(kind))
    lo, hi = np.array(low), np.array(high)
    values = lo + rng.uniform(size=(SAMPLES, len(names))) * (hi - lo)
    values[0] = values[1]  # a repeated row gives the same numbers
    for name, value in unstable.items():
        values[-1, names.index(name)] = value
    design = Design(kind, thesis(), structure, ControllerParameters.default())
    return design, names, values


@pytest.fixture(scope="module", params=sorted(PLANTS))
def reference(request):
    design, names, values = _problem(request.param)
    evaluators = {k: make(design, names) for k, make in BACKENDS.items()}
    outputs = {k: e.evaluate(values) for k, e in evaluators.items()}
    return evaluators, values, outputs


def _tolerance(key: str) -> dict[str, float]:
    if key.endswith(".phase_deg"):
        return {"rel": 0.0, "abs": PHASE_ATOL_DEG}
    if key == "phase_margin_deg":
        return {"rel": MARGIN_RTOL, "abs": 0.0}
    return {"rel": CONTRACT_RTOL, "abs": CONTRACT_RTOL}


def _agree(got: np.ndarray, want: np.ndarray, key: str, mask: np.ndarray) -> None:
    tol = _tolerance(key)
    for k in np.flatnonzero(mask):
        g, w = got[k], want[k]
        if isinstance(w, (bool, np.bool_)):
            assert bool(g) == bool(w), (key, k)
        elif np.isnan(w):
            assert np.isnan(g), (key, k, g)
        else:
            assert g == pytest.approx(w, **tol), (key, k)


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_keys_units_and_agreement_with_the_exact_path(reference, backend):
    evaluators, _, outputs = reference
    evaluator, got, want = evaluators[backend], outputs[backend], outputs["exact"]
    assert isinstance(evaluator, Evaluator)
    assert set(got) == set(evaluator.keys) == set(want)
    assert all(v.shape == (SAMPLES,) for v in got.values())
    stable = want["stable"]
    assert 0 < stable.sum() < SAMPLES, "the seeded box must hold stable and unstable designs"
    np.testing.assert_array_equal(got["stable"], stable)
    for key in want:
        _agree(got[key], want[key], key, stable)
    # usage in SI and L/min: the flow is 6e4 times the m³/s value, far above the travels
    assert np.all(got["sine.flow_l_per_min"][stable] > 1e3 * got["sine.spool_opening_m"][stable])


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_unstable_samples_have_nan_metrics_and_the_algebraic_dc_gain(reference, backend):
    _, _, outputs = reference
    got, want = outputs[backend], outputs["exact"]
    unstable = ~want["stable"]
    for key, v in got.items():
        if key.endswith(".has_peak"):
            assert not v[unstable].any(), key
        elif key.endswith(DEFINED_WHEN_UNSTABLE):
            assert np.isfinite(v[unstable]).all(), key
        else:
            assert np.isnan(v[unstable]).all(), key
    for key in (k for k in want if k.endswith(".dc_gain")):
        _agree(got[key], want[key], key, unstable)


def test_batched_engines_agree_with_each_other_to_1e_9(reference):
    # the batched evaluator and the sweep engine share the modal core: the same maths
    _, _, outputs = reference
    want, batch, sweep = outputs["exact"], outputs["batch"], outputs["sweep"]
    for key in want:
        ref = batch[key]
        if ref.dtype == bool:
            np.testing.assert_array_equal(sweep[key], ref, err_msg=key)
        else:
            np.testing.assert_allclose(sweep[key], ref, rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_rows_are_independent_and_bad_rows_are_refused(reference, backend):
    evaluators, values, outputs = reference
    evaluator, want = evaluators[backend], outputs["exact"]
    one = evaluator.evaluate(values[3])
    for key in want:
        _agree(one[key], want[key][3:4], key, np.ones(1, dtype=bool))
    with pytest.raises(ValueError):
        evaluator.evaluate(values[:, :-1])
    with pytest.raises(ValueError):
        evaluator.evaluate(np.full((1, values.shape[1]), np.nan))
