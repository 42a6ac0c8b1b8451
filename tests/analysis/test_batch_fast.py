"""BatchEvaluator on the fast engine: one compiled function per model structure, keys on demand.

The compiled function takes the model's whole parameter vector, so the same one serves every
design and every plant sample; its matrices are the interpreted CasADi model's, bit for bit.
``needs``/``keys`` skip stages without changing a number; ``usage`` and ``phase_margin`` are
:meth:`BatchEvaluator.evaluate`'s numbers.
"""

import numpy as np
import pytest

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis

STRUCTURE = ControllerStructure(sca="PI", feedback_actuator="servo", rotor_velocity_feedback=True)
VARIABLES = ("layshaft_ratio", "sca_kp", "sca_ki", "blade_mass", "swashplate_stiffness", "f2_f1")
LOW = np.array([0.05, 0.0, 0.2, 5.0, 0.8, 0.0])
HIGH = np.array([0.4, 3.0, 30.0, 15.0, 1.2, 1.5])


def _values(n: int, seed: int = 3) -> np.ndarray:
    values = LOW + np.random.default_rng(seed).uniform(size=(n, LOW.size)) * (HIGH - LOW)
    values[:, 4] *= thesis().swashplate_stiffness
    return values


def _batch(params=None, controller=None, **kw) -> BatchEvaluator:
    return BatchEvaluator(
        "3mass",
        STRUCTURE,
        params or thesis(),
        controller or ControllerParameters.default(),
        VARIABLES,
        **kw,
    )


def test_one_compiled_function_serves_every_design_and_plant_sample():
    # other base plant and controller values: the same compiled function, and at every row the
    # matrices of the interpreted CasADi model at that row's parameter vector, bit for bit
    a = _batch()
    heavy = thesis().replace(swashplate_mass=1.4 * thesis().swashplate_mass, blade_damping=7.0)
    b = _batch(heavy, ControllerParameters.default().replace(sca_kp=2.0, f2_f1=0.5))
    assert a.fast.function is b.fast.function
    values = _values(6)
    for batch in (a, b):
        mats = batch.fast.matrices(values)
        p = batch.parameter_matrix(values)
        i_x = [s.name for s in batch.model.inputs].index("x_i")
        x_r = [s.name for s in batch.model.outputs].index("x_R")
        for k in range(values.shape[0]):
            A, B, C, D = (np.array(x, dtype=float) for x in batch.model.abcd(p[:, k]))
            assert np.array_equal(mats["A"][k], A)
            assert np.array_equal(mats["b"][k], B[:, i_x])
            row = batch.fast.rows["x_R"]
            assert np.array_equal(mats["C"][k, row], C[x_r])
            assert mats["d"][k, row] == D[x_r, i_x]
    # and a row of b is the design with those values, evaluated one at a time
    row = values[1]
    design = Design(
        "3mass",
        heavy.replace(layshaft_ratio=row[0], blade_mass=row[3], swashplate_stiffness=float(row[4])),
        STRUCTURE,
        ControllerParameters.default().replace(sca_kp=row[1], sca_ki=row[2], f2_f1=row[5]),
    )
    ev = evaluate(design)
    out = b.evaluate(values[1:2])
    assert out["x_R.bandwidth_hz"][0] == pytest.approx(ev.channels["x_R"].bandwidth_hz, rel=1e-9)
    assert out["phase_margin_deg"][0] == pytest.approx(ev.margins.phase_margin_deg, rel=1e-8)


def test_needs_skip_stages_but_not_numbers():
    values = _values(40)
    values[-1, 5] = 3.0  # a fast feedback actuator destabilises the servo loop
    full = _batch().evaluate(values)
    assert 0 < full["stable"].sum() < values.shape[0]
    needs = ("x_R.bandwidth_hz", "x_R.peak_db", "phase_margin_deg", "sine.flow_l_per_min")
    part = _batch(needs=needs).evaluate(values)
    assert set(part) == set(_batch(needs=needs).keys) == {"stable", "max_real_pole", *needs}
    for key, value in part.items():
        assert np.array_equal(value, full[key], equal_nan=True), key
    # per call, with each design's own frequency given by a function of the chunk's metrics
    own = _batch().evaluate(values, usage_frequency_hz=lambda m: 0.5 * m["x_R.bandwidth_hz"])
    only = _batch().evaluate(
        values,
        keys=("sine.piston_travel_m",),
        usage_frequency_hz=lambda m: 0.5 * m["x_R.bandwidth_hz"],
    )
    assert list(only) == ["stable", "max_real_pole", "sine.piston_travel_m"]
    assert np.array_equal(only["sine.piston_travel_m"], own["sine.piston_travel_m"], equal_nan=True)
    assert not np.array_equal(own["sine.piston_travel_m"], full["sine.piston_travel_m"])


def test_usage_and_phase_margin_alone_are_evaluates_numbers():
    batch = _batch()
    values = _values(16, seed=8)
    full = batch.evaluate(values)
    usage = batch.usage(values, full["x_R.bandwidth_hz"])
    for key, value in usage.items():
        assert np.array_equal(value, full[key], equal_nan=True), key
    assert np.array_equal(batch.phase_margin(values), full["phase_margin_deg"], equal_nan=True)
