"""The Eigen decomposition (design/analysis/eigen.py) against numpy.linalg.eig and direct solves."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from swashlab.design.analysis import eigen, kernels
from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.modal import ModalStack
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.robustness.sweep import SweepEvaluator
from swashlab.models import thesis

EPS = np.finfo(float).eps


def _loops(kind: str, n: int, seed: int) -> tuple[SweepEvaluator, np.ndarray]:
    """The fast engine of a P-SCA loop of ``kind`` at ``n`` random layshaft ratios, SCA gains
    and bulk moduli [Pa]."""
    design = Design(kind, thesis(), ControllerStructure(sca="P"), ControllerParameters.default())
    variables = ("layshaft_ratio", "sca_kp", "bulk_modulus")
    values = np.random.default_rng(seed).uniform([0.08, 0.3, 0.7e9], [0.3, 2.5, 1.6e9], (n, 3))
    return SweepEvaluator(design, variables, channels=("x_p", "x_R")), values


def _badly_scaled(n_matrices: int, n: int, seed: int) -> np.ndarray:
    """Random matrices D M D⁻¹ with D spanning eight decades: what balancing is for."""
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n_matrices, n, n)) - 3.0 * np.eye(n)
    d = 10.0 ** rng.uniform(-4.0, 4.0, size=(n_matrices, n))
    return d[:, :, None] * m / d[:, None, :]


def _matrices() -> list[np.ndarray]:
    ev2, v2 = _loops("2mass", 300, 1)
    ev3, v3 = _loops("3mass", 300, 2)
    return [ev2.matrices(v2)["A"], ev3.matrices(v3)["A"], _badly_scaled(300, 9, 3)]


def test_the_extension_is_built_where_a_cpp_compiler_is() -> None:
    """The install builds the solver wherever it can: on such a machine the engine uses it."""
    if shutil.which("c++") is None and shutil.which("g++") is None:
        assert not eigen.available()
    else:
        assert eigen.available(), eigen.reason()
        assert eigen.reason() == ""


@pytest.mark.parametrize("case", range(3), ids=["2mass", "3mass", "badly-scaled"])
def test_the_decomposition_is_numpys_to_rounding(case: int) -> None:
    """Same eigenvalues, unit-norm eigenvectors in numpy's conjugate-pair form, a backward
    error at rounding level, and G(jω) from the modes equal to a direct solve."""
    a = _matrices()[case]
    got = eigen.eig(a)
    assert got is not None
    lam, v = got
    lam_np, v_np = np.linalg.eig(a)
    norm = np.linalg.norm(a, axis=(1, 2))
    n = a.shape[-1]
    # each of numpy's eigenvalues has Eigen's nearest within its condition x rounding
    w_left = np.linalg.inv(v_np)
    kappa = np.linalg.norm(w_left, axis=2) * np.linalg.norm(v_np, axis=1)
    gap = np.abs(lam_np[:, :, None] - lam[:, None, :]).min(axis=2)
    assert (gap <= 100 * n * EPS * kappa * norm[:, None]).all()
    residual = np.linalg.norm(a @ v - v * lam[:, None, :], axis=1)
    assert (residual <= 20 * n * EPS * norm[:, None]).all()
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=4 * n * EPS)
    pair = lam.imag > 0
    rows, k = np.nonzero(pair)
    assert (lam[rows, k + 1] == np.conj(lam[rows, k])).all()
    assert (v[rows, :, k + 1] == np.conj(v[rows, :, k])).all()
    first = np.concatenate([np.zeros((a.shape[0], 1), bool), pair[:, :-1]], axis=1)
    assert ((lam.imag >= 0) | first).all()  # Im λ > 0 first in each pair
    # the transfer function from the modes against a dense solve, with numpy's decomposition
    rng = np.random.default_rng(case)
    b, c = rng.normal(size=(a.shape[0], n)), rng.normal(size=(a.shape[0], n))
    w = 2 * np.pi * 3.0

    def from_modes(lam_k, v_k):
        r = np.einsum("ij,ijk->ik", c, v_k) * np.einsum("ijk,ik->ij", np.linalg.inv(v_k), b)
        return np.sum(r / (1j * w - lam_k), axis=1)

    direct = np.einsum(
        "ij,ij->i", c, np.linalg.solve(1j * w * np.eye(n) - a, b[:, :, None])[:, :, 0]
    )
    err = np.abs(from_modes(lam, v) / direct - 1)
    err_np = np.abs(from_modes(lam_np, v_np) / direct - 1)
    cond_v = np.linalg.cond(v)
    assert (err <= 100 * n * EPS * cond_v * np.linalg.cond(v_np)).all()
    assert np.median(err) <= 10 * np.median(err_np) + 1e-14


def test_real_poles_only_give_real_arrays_like_numpy() -> None:
    """numpy returns real arrays when no matrix of the stack has a complex pole; so does eig."""
    rng = np.random.default_rng(5)
    t = rng.normal(size=(20, 6, 6))
    a = t @ (np.diag(-np.arange(1.0, 7.0)) @ np.linalg.inv(t))
    lam, v = eigen.eig(a)
    lam_np, v_np = np.linalg.eig(a)
    assert lam.dtype == lam_np.dtype == np.float64 and v.dtype == v_np.dtype
    np.testing.assert_allclose(np.sort(lam), np.sort(lam_np), rtol=1e-10)


def test_what_eig_leaves_to_numpy() -> None:
    """None where numpy must answer; ModalStack then raises numpy's errors."""
    a = _badly_scaled(4, 5, 9)
    bad = a.copy()
    bad[2, 1, 1] = np.nan
    assert eigen.eig(bad) is None
    with pytest.raises(np.linalg.LinAlgError):
        ModalStack(bad)
    assert eigen.eig(np.zeros((2, 65, 65))) is None
    assert eigen.eig(a.astype(complex)) is None
    assert eigen.eig(a[0]) is None  # one matrix, not a stack
    with eigen.enabled(False):
        assert eigen.eig(a) is None and "switched off" in eigen.reason()
    with kernels.enabled(False):
        assert eigen.eig(a) is None and "modal kernels are off" in eigen.reason()
    assert eigen.eig(a) is not None


def test_the_engine_on_eigen_agrees_with_the_engine_on_numpy() -> None:
    """Every metric of the fast engine with either decomposition within the contract's 1e-9."""
    ev, values = _loops("3mass", 200, 11)
    new = ev.evaluate(values)
    with eigen.enabled(False):
        ref = ev.evaluate(values)
    assert new.keys() == ref.keys()
    scale = np.abs(ev.matrices(values)["A"]).max()
    for key in ref:
        if ref[key].dtype == bool:
            np.testing.assert_array_equal(new[key], ref[key], err_msg=key)
        elif key == "max_real_pole":
            np.testing.assert_allclose(new[key], ref[key], rtol=0, atol=1e-13 * scale)
        else:
            np.testing.assert_allclose(new[key], ref[key], rtol=1e-9, atol=1e-14, err_msg=key)
    assert np.isfinite(new["phase_margin_deg"]).sum() > 150
