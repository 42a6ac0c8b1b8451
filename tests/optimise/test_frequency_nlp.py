"""The numpy bandwidth NLP against the MX formulation it replaces: values and exact Jacobian."""

import casadi as ca
import numpy as np
import pytest

from swashlab.design.analysis.symbolic import SymbolicDesign
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.optimise import ipopt
from swashlab.design.optimise.frequency_nlp import matrix_function
from swashlab.models import thesis

STRUCTURE = ControllerStructure(
    sca="PI", feedback_actuator="servo", rotor_velocity_feedback=True, pressure_feedback=True
)
VARIABLES = ("layshaft_ratio", "sca_kp", "sca_ki", "f2_f1", "rotor_velocity_gain")


def _problem() -> ipopt.BandwidthProblem:
    return ipopt.BandwidthProblem(
        kind="3mass",
        structure=STRUCTURE,
        params=thesis(),
        controller=ControllerParameters.default(),
        variables=VARIABLES,
        low=(0.01, 0.0, 0.1, 0.0, -0.2),
        high=(0.6, 5.0, 50.0, 3.0, 0.2),
        peak_max_db={"x_R": 1.0},
        phase_margin_min_deg=45.0,
        sine_spool_max_m=1e-3,
        sine_flow_max_l_per_min=19.73,
        sine_travel_max_m=0.04,
    )


def _reference(problem, params):
    """The MX constraints of one sample (ipopt._sample_constraints) and their Jacobian in
    (z, w_b, w_usage), as the formulation built them before."""
    sym = SymbolicDesign(
        problem.kind, problem.structure, problem.variables, params, problem.controller
    )
    wb, wu = ca.MX.sym("wb"), ca.MX.sym("wu")
    g, lbg, ubg = ipopt._sample_constraints(sym, problem, wb, wu)
    g = ca.vertcat(*g)
    inputs = ca.vertcat(sym.z, wb, wu)
    return ca.Function("ref", [sym.z, wb, wu], [g, ca.jacobian(g, inputs)]), lbg, ubg


PLANTS = [thesis(), thesis().replace(blade_mass=1.3 * thesis().blade_mass)]


@pytest.fixture(scope="module")
def refs():
    return [_reference(_problem(), p) for p in PLANTS]  # slow to build: once for both tests


@pytest.mark.parametrize("usage_at", ["guaranteed", "each_sample"])
def test_constraints_and_jacobian_equal_the_mx_formulation(usage_at, refs):
    problem = _problem()
    form = ipopt._Formulation(problem, PLANTS, usage_at=usage_at)
    lbg = np.concatenate([np.r_[lo, 0.0] for _, lo, _ in refs])
    ubg = np.concatenate([np.r_[hi, np.inf] for _, _, hi in refs])
    np.testing.assert_array_equal(form.lbg, lbg)
    np.testing.assert_array_equal(form.ubg, ubg)
    lo, hi = form.lo, form.hi
    rng = np.random.default_rng(7)
    scale = 2 * np.pi * ipopt.F_REF_HZ
    n_z = len(lo)
    for _ in range(2):
        u, t = rng.random(n_z), 0.7
        w = np.array([0.8, 0.9])  # each sample's crossing / F_REF, >= t
        g, jac = form.constraints.fun(np.r_[u, t, w])
        z = lo + u * (hi - lo)
        rows = 0
        for i, (ref, _, _) in enumerate(refs):
            usage = t if usage_at == "guaranteed" else w[i]
            g_ref, j_ref = (np.array(v) for v in ref(z, scale * w[i], scale * usage))
            m = g_ref.size
            np.testing.assert_allclose(g[rows : rows + m], g_ref.ravel(), rtol=1e-9, atol=1e-12)
            expected = np.zeros((m, jac.shape[1]))
            expected[:, :n_z] = j_ref[:, :n_z] * (hi - lo)
            expected[:, n_z + 1 + i] += j_ref[:, n_z] * scale
            expected[:, n_z if usage_at == "guaranteed" else n_z + 1 + i] += (
                j_ref[:, n_z + 1] * scale
            )
            tol = 1e-9 * np.abs(expected).max()
            np.testing.assert_allclose(jac[rows : rows + m], expected, rtol=1e-7, atol=tol)
            assert g[rows + m] == pytest.approx(w[i] - t)  # w_s >= t
            rows += m + 1


def test_matrix_function_is_built_once_per_model_structure_and_variables():
    first = matrix_function("3mass", STRUCTURE, VARIABLES)
    assert matrix_function("3mass", STRUCTURE, VARIABLES) is first
    p1 = ipopt._Formulation(_problem()).parts[0]
    assert p1.fun is first


def test_the_compiled_matrix_row_equals_casadis_function_bit_for_bit():
    """The constraints read the matrices from one compiled row; CasADi's own function is the
    reference, in values and in the arrays' layouts (so every later BLAS call is the same)."""
    fun = matrix_function("3mass", STRUCTURE, VARIABLES)
    assert fun.rows.compiled, fun.rows.reason
    p0 = fun.parameter_vector(thesis(), ControllerParameters.default())
    rng = np.random.default_rng(5)
    for _ in range(20):
        z = rng.uniform((0.01, 0.0, 0.1, 0.0, -0.2), (0.6, 5.0, 50.0, 3.0, 0.2))
        p = p0 * rng.uniform(0.7, 1.3, p0.size)
        mats, ders = fun(z, p)
        out = fun.function(z, p)
        for got, want in zip(mats, out[:8], strict=True):
            want = np.array(want, float)
            assert np.array_equal(got, want) and got.strides == want.strides
        for (rows, cols), got, jac in zip(fun.shapes, ders, out[8:], strict=True):
            want = np.array(jac, float).reshape(cols, rows, fun.n_z).transpose(2, 1, 0)
            assert np.array_equal(got, want) and got.strides == want.strides
        assert np.abs(ders[0]).max() > 0  # A depends on the design


def test_a_starts_bandwidth_is_the_exact_evaluations_and_unstable_starts_are_skipped():
    """IPOPT's start reads only the exact bandwidth (not a whole ``evaluate``): the same number,
    bit for bit, and an unstable start is skipped before IPOPT runs."""
    from swashlab.design.analysis.evaluation import evaluate

    problem = _problem()
    sym = SymbolicDesign(
        problem.kind, problem.structure, problem.variables, problem.params, problem.controller
    )
    stable, unstable = (0.3, 1.0, 10.0, 0.5, 0.0), (0.6, 5.0, 50.0, 3.0, 0.2)
    design = problem.design(np.array(stable), sym)
    want = evaluate(design).channels[problem.output].bandwidth_hz
    assert 3.9 < want < 4.0
    assert ipopt._start_bandwidth_hz(design, problem.output) == want
    bad = problem.design(np.array(unstable), sym)
    assert not evaluate(bad).stable
    assert np.isnan(ipopt._start_bandwidth_hz(bad, problem.output))
    (start,) = ipopt.solve_bandwidth(problem, starts=[unstable], n_random=0).starts
    assert start.status == "unstable start" and not start.success and start.iterations == 0
