"""The fast engine's usage at per-row pilot-sine frequencies equals BatchEvaluator's.

What an optimiser's robust reading needs (each plant sample follows the guaranteed bandwidth's
sine): ``SweepEvaluator.evaluate(values, usage_frequency_hz=...)`` with an array or a function
of the chunk's metrics, against :meth:`BatchEvaluator.usage` / :meth:`BatchEvaluator.evaluate`
(independent matrices by ``Function.map``, their own residues).
"""

from __future__ import annotations

import numpy as np

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.robustness.sweep import SweepEvaluator
from swashlab.models import thesis

VARIABLES = ("layshaft_ratio", "sca_kp", "blade_mass")


def _setup():
    design = Design(
        "3mass",
        thesis(),
        ControllerStructure(sca="PI", feedback_actuator="servo"),
        ControllerParameters.default(sca_kp=1.0, sca_ki=10.0),
    )
    rng = np.random.default_rng(11)
    values = rng.uniform([0.08, 0.3, 6.0], [0.3, 2.5, 14.0], size=(40, 3))
    batch = BatchEvaluator(
        design.kind, design.structure, design.params, design.controller, VARIABLES
    )
    return SweepEvaluator(design, VARIABLES, channels=("x_p", "x_R")), batch, values


def test_usage_at_an_array_of_frequencies_per_row() -> None:
    fast, batch, values = _setup()
    f = np.linspace(1.0, 12.0, values.shape[0])
    f[3] = np.nan  # no sine for this row: nan usage
    got = fast.evaluate(values, chunk=16, usage_frequency_hz=f)
    ref = batch.usage(values, f)
    assert ref.keys() <= got.keys()
    for key, want in ref.items():
        assert np.isnan(got[key][3]) and np.isnan(want[3])
        np.testing.assert_allclose(got[key], want, rtol=1e-9, atol=0.0, equal_nan=True)
    default = fast.evaluate(values)  # at each row's own bandwidth: different numbers
    assert not np.allclose(default["sine.spool_opening_m"], got["sine.spool_opening_m"])


def test_usage_at_a_function_of_the_chunk_metrics() -> None:
    fast, batch, values = _setup()

    def half_bandwidth(chunk: dict[str, np.ndarray]) -> np.ndarray:
        return 0.5 * chunk["x_R.bandwidth_hz"]

    got = fast.evaluate(values, chunk=16, usage_frequency_hz=half_bandwidth)
    ref = batch.evaluate(values, chunk=16, usage_frequency_hz=half_bandwidth)
    for key in [k for k in ref if k.startswith("sine.")]:
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-9, atol=0.0, equal_nan=True)
        assert np.isfinite(got[key]).all()
