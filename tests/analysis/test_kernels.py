"""The compiled modal kernels give bit-identical numbers to the numpy loops they replace.

Reference: each caller's own numpy path (``kernels.enabled(False)``), on random inputs spanning
many magnitudes and on real 3-mass closed loops through the sweep's fast engine and
:func:`~swashlab.design.analysis.batch_metrics.batch_frequency_metrics`. The eigenvector
inverse and residues (:func:`~swashlab.design.analysis.kernels.modal_inverse`) are the
exception: a real-form LU, not numpy's complex inverse, so they agree to rounding (κ·ε).
"""

from __future__ import annotations

import numpy as np
import pytest

from swashlab.design.analysis import batch_metrics, eigen, kernels, modal
from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.robustness.sweep import SweepEvaluator
from swashlab.models import thesis

pytestmark = pytest.mark.skipif(not kernels.available(), reason=kernels.reason() or "on")


def _random(seed: int, K: int = 64, M: int = 70, m: int = 9):
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-2, 5, size=(K, 1))
    mu = (rng.normal(size=(K, m)) + 1j * rng.normal(size=(K, m))) * scale**2
    mu[:, -1] = -1.0 + 0.0j  # a padding term
    c = rng.normal(size=(K, m)) + 1j * rng.normal(size=(K, m))
    c[:, -1] = 0.0
    x = np.sort(np.abs(rng.normal(size=(K, M))) * scale**2, axis=1)
    x[:, 0] = 0.0
    b = np.concatenate([x[:, 1:], np.full((K, 1), np.inf)], axis=1)  # with tails
    return rng, mu, c, x, b


def _equal(a, b) -> bool:
    return all(np.array_equal(u, v, equal_nan=True) for u, v in zip(a, b, strict=True))


@pytest.mark.parametrize("seed", [0, 1])
def test_point_kernels_are_bit_identical(seed: int) -> None:
    rng, mu, c, x, b = _random(seed)
    d2 = rng.random(x.shape[0])
    rows = rng.integers(0, x.shape[0], size=200)
    with kernels.enabled(False):
        assert not kernels.available()
        ref = [
            batch_metrics._eval_points(x, mu, c, d2),
            modal._h(x, mu, c, d2),
            modal._h(x[:, 3:4].copy(), mu, c, d2),  # the one-point branch: numpy's sum order
            modal._h(x[rows, 5:6], mu[rows], c[rows], d2[rows]),
            modal.interval_sums(x, b, mu, np.abs(c), highest=6, exact_tail=True),
            modal.interval_sums(x, b, mu, np.abs(c)),
        ]
    new = [
        batch_metrics._eval_points(x, mu, c, d2),
        modal._h(x, mu, c, d2),
        modal._h(x[:, 3:4].copy(), mu, c, d2),
        kernels.h_points(x[rows, 5:6], mu, c, d2, rows=rows),
        modal.interval_sums(x, b, mu, np.abs(c), highest=6, exact_tail=True),
        modal.interval_sums(x, b, mu, np.abs(c)),
    ]
    for r, n in zip(ref, new, strict=True):
        assert _equal(r, n)


def test_g_neg_matches_numpy_complex_division_and_sum() -> None:
    rng = np.random.default_rng(3)
    for n in (3, 7, 13, 40, 140):  # pairwise summation's branches
        lam = (rng.normal(size=(50, n)) + 1j * rng.normal(size=(50, n))) * 100.0
        r = rng.normal(size=(50, n)) + 1j * rng.normal(size=(50, n))
        D = rng.normal(size=50)
        lk = lam[:, :4]
        ref = D[:, None] + np.sum(r[:, None, :] / (-lk[:, :, None] - lam[:, None, :]), axis=2)
        assert np.array_equal(kernels.g_neg(lk, lam, r, D), ref)


PI_LOOP = Design(
    "3mass",
    thesis(),
    ControllerStructure(sca="PI", feedback_actuator="servo"),
    ControllerParameters.default(sca_kp=1.0, sca_ki=10.0),
)
"""The real 3-mass PI loop of the engine cases, swept in :data:`PI_VARIABLES`."""
PI_VARIABLES = ("layshaft_ratio", "sca_kp", "blade_mass", "blade_stiffness")


def _sweep_case(seed: int, n: int) -> tuple[SweepEvaluator, np.ndarray]:
    """The fast engine on real 3-mass PI loops and ``n`` random samples of four parameters."""
    values = np.random.default_rng(seed).uniform(
        [0.08, 0.3, 6.0, 2e5], [0.3, 2.5, 14.0, 8e5], size=(n, 4)
    )
    return SweepEvaluator(PI_LOOP, PI_VARIABLES, channels=("x_p", "x_R"), phase=("x_R",)), values


def test_sweep_engine_and_batch_metrics_unchanged_bit_for_bit() -> None:
    """Real 3-mass closed loops: every metric of the fast engine equal with and without."""
    ev, values = _sweep_case(7, 300)
    new = ev.evaluate(values)
    m = ev.matrices(values)
    row = ev.rows["x_R"]
    fm_new = batch_metrics.batch_frequency_metrics(m["A"], m["b"], m["C"][:, row], m["d"][:, row])
    with kernels.enabled(False, modal=True):  # the same V⁻¹ and residues
        ref = ev.evaluate(values)
        fm_ref = batch_metrics.batch_frequency_metrics(
            m["A"], m["b"], m["C"][:, row], m["d"][:, row]
        )
    assert new.keys() == ref.keys()
    for key in ref:
        assert np.array_equal(new[key], ref[key], equal_nan=True), key
    assert np.isfinite(new["phase_margin_deg"]).sum() > 250  # the crossovers were exercised
    assert np.isfinite(new["x_R.bandwidth_hz"]).sum() > 250
    for field in ("bandwidth_hz", "upper_bandwidth_hz", "peak_db", "peak_hz", "dc_gain"):
        assert np.array_equal(getattr(fm_new, field), getattr(fm_ref, field), equal_nan=True)


def test_batch_evaluator_unchanged_bit_for_bit() -> None:
    """The optimisers' evaluator (its own matrices and residues) through the same kernels."""
    design_kind, structure = "3mass", ControllerStructure(sca="PI", feedback_actuator="servo")
    variables = ("layshaft_ratio", "sca_kp", "sca_ki")
    batch = BatchEvaluator(
        design_kind, structure, thesis(), ControllerParameters.default(), variables
    )
    values = np.random.default_rng(8).uniform([0.08, 0.3, 1.0], [0.3, 2.5, 20.0], size=(60, 3))
    new = batch.evaluate(values)
    with kernels.enabled(False, modal=True):  # the same V⁻¹ and residues
        ref = batch.evaluate(values)
    for key in ref:
        assert np.array_equal(new[key], ref[key], equal_nan=True), key
    assert np.isfinite(new["phase_margin_deg"]).sum() > 40


def test_rows_are_validated() -> None:
    _, mu, c, x, _ = _random(0, K=4, M=3)
    with pytest.raises(ValueError, match="rows"):
        kernels.eval_points(x, mu, c, np.ones(4), rows=np.array([0, 1, 2, 9]))
    with pytest.raises(ValueError, match="pass rows"):
        kernels.eval_points(x[:2], mu, c, np.ones(4))


def test_modal_inverse_and_residues_agree_with_numpy_to_rounding() -> None:
    """V⁻¹ from the real form equals numpy's complex inverse to κ(V)·4ε; residues likewise."""
    rng = np.random.default_rng(11)
    for n in (1, 2, 5, 13):
        a = rng.normal(size=(400, n, n)) * 10.0 ** rng.uniform(-3, 3, size=(400, 1, 1))
        a[0] = np.diag(np.arange(1.0, n + 1))  # real modes only
        lam, v = np.linalg.eig(a)
        v_inv, status, f_v, f_inv = kernels.modal_inverse(lam, v)
        assert (status == 0).all()
        ref = np.linalg.inv(v)
        scale = np.abs(ref).max(axis=(1, 2)) * np.linalg.cond(v)
        assert (np.abs(v_inv - ref).max(axis=(1, 2)) <= 4 * n * np.finfo(float).eps * scale).all()
        np.testing.assert_allclose(f_v, np.linalg.norm(v, axis=(1, 2)), rtol=1e-14)
        np.testing.assert_allclose(f_inv, np.linalg.norm(ref, axis=(1, 2)), rtol=1e-12)
        b, c = rng.normal(size=(400, n)), rng.normal(size=(400, 3, n))
        r = modal.residues(v, v_inv, b, c)
        with kernels.enabled(True, modal=False):
            r_ref = modal.residues(v, ref, b, c)
            r1 = modal.residues(v, ref, b, c[:, 1])
        tol = 4 * n * np.finfo(float).eps * np.abs(r_ref).max(axis=(1, 2)) * np.linalg.cond(v)
        assert (np.abs(r - r_ref).max(axis=(1, 2)) <= tol).all()
        np.testing.assert_array_equal(modal.residues(v, v_inv, b, c[:, 1]), r[:, 1])
        assert np.abs(r[:, 1] - r1).max() <= tol.max()
    # a singular eigenvector matrix (a defective A) is reported, as numpy's LinAlgError
    _, status, f_v, _ = kernels.modal_inverse(np.zeros((1, 2)), np.ones((1, 2, 2), complex))
    assert status[0] == 1 and np.isinf(f_v[0])
    # not numpy's conjugate-pair form: left to numpy
    lam = np.array([[1.0 + 1.0j, 2.0 + 0.0j]])
    _, status, _, _ = kernels.modal_inverse(lam, np.eye(2, dtype=complex)[None])
    assert status[0] == 2


def test_sweep_engine_with_every_kernel_off_agrees_to_1e_12() -> None:
    """With numpy's inverse too (no compiler), the engine's numbers move by rounding only
    (both with numpy's eig: tests/analysis/test_eigen.py compares the decompositions)."""
    ev, values = _sweep_case(12, 200)
    with eigen.enabled(False):
        new = ev.evaluate(values)
        with kernels.enabled(False):
            assert not kernels.modal_available()
            ref = ev.evaluate(values)
    for key in ref:
        if ref[key].dtype == bool:
            np.testing.assert_array_equal(new[key], ref[key], err_msg=key)
        else:
            np.testing.assert_allclose(new[key], ref[key], rtol=1e-12, atol=1e-14, err_msg=key)


def _single_intervals(seed: int, n: int = 500):
    """One interval per row (the bisection rounds' calls), rows drawn with repeats, tails too."""
    rng, mu, c, x, b = _random(seed)
    rows = rng.integers(0, x.shape[0], size=n)
    col = rng.integers(0, x.shape[1], size=n)
    a1, b1 = x[rows, col][:, None], b[rows, col][:, None]
    return rng, mu, c, rows, a1, b1


@pytest.mark.parametrize("seed", [0, 1])
def test_single_interval_certificates_are_bit_identical(seed: int) -> None:
    """M = 1 (the rounds): the row-tiled certificates equal the numpy certificates."""
    rng, mu, c, rows, a1, b1 = _single_intervals(seed)
    assert np.isinf(b1).any()
    K, absc = mu.shape[0], np.abs(c)
    d2 = rng.random(K)
    F = [kernels.eval_points(v, mu, c, d2, rows=rows) for v in (a1, np.where(np.isinf(b1), a1, b1))]
    ends = (a1, b1, *F[0], *F[1])
    model = batch_metrics._Model(mu, c, absc, d2)
    L2, zero_dc = d2 * rng.uniform(0.3, 0.7, K), rng.random(K) < 0.1
    x_peak_max = np.full(K, np.inf)
    h = [modal._h_rows(v, mu, c, d2, rows) for v in (a1, np.where(np.isinf(b1), a1, b1))]
    h_ends = (a1, b1, h[0][0], h[1][0], h[0][1], h[1][1])
    new_fm = batch_metrics._certify(ends, model, rows, L2, zero_dc, x_peak_max)
    new_h = modal._certify(*h_ends, mu[rows], absc[rows], d2[rows])
    with kernels.enabled(False):
        ref_fm = batch_metrics._certify(ends, model, rows, L2, zero_dc, x_peak_max)
        ref_h = modal._certify(*h_ends, mu[rows], absc[rows], d2[rows])
    assert _equal(new_fm, ref_fm)
    assert _equal(new_h, ref_h)
    assert 0 < new_h[0].sum() < new_h[0].size  # both verdicts occur


def _closed_loops(n: int = 400):
    values = np.random.default_rng(21).uniform(
        [0.05, 0.2, 5.0, 1e5], [0.35, 3.0, 16.0, 9e5], size=(n, 4)
    )
    ev = SweepEvaluator(PI_LOOP, PI_VARIABLES, channels=("x_R",))
    return ev, ev.matrices(values)


def _loop_transfers(m: dict[str, np.ndarray]):
    """The stable, modal rows' loop transfers T (poles, residues, feedthrough) of matrices m."""
    stack = modal.ModalStack(m["A"])
    ok = np.flatnonzero(stack.stable & stack.modal_ok)
    g = 1.0 / (1.0 - m["d_cmd"][ok])
    r_t = stack.residues(m["b_brk"], m["c_cmd"][:, None, :], ok)[:, 0, :] * (g**2)[:, None]
    return stack, ok, (stack.lam[ok], r_t, m["d_cmd"][ok] * g)


def test_bisection_rounds_in_c_give_the_numpy_rounds_brackets(monkeypatch) -> None:
    """The rounds in one C call (kernels.bisect_h/bisect_fm) against the numpy rounds, on the
    same certificate kernels: phase margins, failures and channel metrics bit for bit."""
    ev, m = _closed_loops()
    stack, ok, loop = _loop_transfers(m)
    row = ev.rows["x_R"]
    r_ch = stack.residues(m["b"], m["C"][:, row, :], ok)
    monkeypatch.setattr(kernels, "pm_crossings", lambda *args: None)  # the unfused path

    def run():
        pm = modal.phase_margins_from_t(*loop)
        fm = batch_metrics.certified_fast_path(
            stack.lam[ok], r_ch, m["d"][ok, row], batch_metrics.LEVEL_SQ_3DB
        )
        return pm, fm

    calls: dict[str, list[int]] = {"h": [], "fm": []}
    bisect_h, bisect_fm = kernels.bisect_h, kernels.bisect_fm

    def counted(key, fn):
        def call(*args):
            calls[key].append(args[0].size)  # the intervals the grid left undecided
            return fn(*args)

        return call

    monkeypatch.setattr(kernels, "bisect_h", counted("h", bisect_h))
    monkeypatch.setattr(kernels, "bisect_fm", counted("fm", bisect_fm))
    (pm, failed), (fm, fm_failed) = run()
    assert len(calls["h"]) == len(calls["fm"]) == 1  # the compiled rounds ran, on intervals
    assert calls["h"][0] > 100 and calls["fm"][0] > 100
    monkeypatch.setattr(kernels, "bisect_h", lambda *args: None)
    monkeypatch.setattr(kernels, "bisect_fm", lambda *args: None)
    (pm_ref, failed_ref), (fm_ref, fm_failed_ref) = run()
    assert np.array_equal(pm, pm_ref, equal_nan=True)
    assert np.array_equal(failed, failed_ref) and np.array_equal(fm_failed, fm_failed_ref)
    for key in fm_ref:
        assert np.array_equal(fm[key], fm_ref[key], equal_nan=True), key
    assert np.isfinite(pm).sum() > 300 and fm["has_peak"].sum() > 100


def test_growing_capacity_retries_only_on_overflow() -> None:
    seen = []

    def attempt(cap: int):
        seen.append(cap)
        return (3, None) if cap < 100 else (0, cap)

    assert kernels._growing(attempt, 10) == 160 and seen == [10, 40, 160]
    assert kernels._growing(lambda cap: (4, cap), 10) is None  # out of memory: numpy path


def _random_loops(seed: int, K: int = 300, n: int = 11):
    """Random stable T: 1-5 lightly or heavily damped pairs, real poles (rows of different term
    counts: padding); some rows without a crossover, some with one in the grid's tail."""
    rng = np.random.default_rng(seed)
    lam = np.empty((K, n), dtype=complex)
    r = np.empty((K, n), dtype=complex)
    for i in range(K):
        pairs = rng.integers(1, 6)
        wn = 10.0 ** rng.uniform(-1, 4, size=pairs)
        zeta = 10.0 ** rng.uniform(-3, 0.3, size=pairs)
        p = wn * (-zeta + 1j * np.sqrt(np.abs(1.0 - zeta**2)))
        q = rng.normal(size=pairs) + 1j * rng.normal(size=pairs)
        real = -(10.0 ** rng.uniform(-1, 4, size=n - 2 * pairs))
        lam[i] = np.concatenate([np.ravel([p, p.conj()], "F"), real])
        r[i] = np.concatenate([np.ravel([q, q.conj()], "F"), rng.normal(size=n - 2 * pairs)])
        r[i] *= np.abs(lam[i]) * 10.0 ** rng.uniform(-1, 1)
    dd = rng.normal(size=K)
    dd[:20] = 50.0 + np.abs(r[:20]).sum(axis=1)  # |e| above every term: no crossover
    sel, valid, _ = modal.pair_terms(lam)
    lk, rk = np.take_along_axis(lam, sel, axis=1), np.take_along_axis(r, sel, axis=1)
    c_sum = np.where(valid, -(np.where(lk.imag > 0, 2.0, 1.0) * lk * rk).real, 0.0).sum(axis=1)
    dd[20:40] = -0.5 - 1e-9 * np.sign(c_sum[20:40])  # Re T + 1/2 → 0 against Σc/ω²: far out
    return lam, r, dd


@pytest.mark.parametrize("seed", [0, 1])
def test_fused_phase_margins_are_bit_identical(seed: int, monkeypatch) -> None:
    """kernels.pm_crossings (grid, certificates, rounds, Newton, T in one call) against the
    unfused kernels and numpy: real 3-mass loops, random ones (no crossover, tail, padding) and
    real poles only, with the output capacity too small at first too (the retries)."""
    ev, values = _sweep_case(seed + 30, 300)
    lam, r, dd = _random_loops(seed)
    real = (-np.abs(lam.real) - 1.0 + 0j, r.real + 0j, dd)  # real poles only: no local terms
    cases = [_loop_transfers(ev.matrices(values))[2], (lam, r, dd), real]
    fused = [modal.phase_margins_from_t(*case) for case in cases]
    growing = kernels._growing
    monkeypatch.setattr(kernels, "_growing", lambda attempt, cap: growing(attempt, 1))
    assert _equal(fused, [modal.phase_margins_from_t(*case) for case in cases])
    monkeypatch.setattr(kernels, "pm_crossings", lambda *args: None)
    unfused = [modal.phase_margins_from_t(*case) for case in cases]
    with kernels.enabled(False, modal=True):
        ref = [modal.phase_margins_from_t(*case) for case in cases]
    for pm, pm_unfused, pm_ref in zip(fused, unfused, ref, strict=True):
        assert _equal(pm, pm_unfused) and _equal(pm, pm_ref)
    loops, rand = fused[0][0], fused[1][0]
    assert np.isfinite(loops).sum() > 250 and np.isfinite(fused[2][0]).sum() > 100
    assert np.isinf(rand[:20]).all() and np.isfinite(rand).sum() > 150
    assert np.isfinite(rand[20:40]).sum() > 15


def test_pair_terms_kernel_gives_the_numpy_indices() -> None:
    """Real poles, Im λ = −0.0, nan and pairs in any order; the gathers as np.take_along_axis."""
    rng = np.random.default_rng(5)
    lam = rng.normal(size=(200, 9)) + 1j * rng.normal(size=(200, 9))
    lam[::3, :4] = lam[::3, :4].real
    lam[1::7, 2] = complex(1.0, -0.0)
    lam[2::11, 5] = np.nan
    r = rng.normal(size=lam.shape) + 1j * rng.normal(size=lam.shape)
    sel, valid, local, gathered = kernels.pair_terms(lam, lam, r)
    with kernels.enabled(False):
        ref = modal.pair_terms(lam)
    assert _equal((sel, valid, local), ref)
    assert _equal(gathered, [np.take_along_axis(v, ref[0], axis=1) for v in (lam, r)])
    assert 0 < local.sum() < valid.sum() < valid.size


def test_smallest_abs_is_the_first_of_the_lexsort() -> None:
    """Ties of |value| (±x, repeats), nan, rows without any: the numpy sort's choice."""
    rng = np.random.default_rng(6)
    K, n = 300, 900
    rows = rng.integers(0, K - 20, size=n)
    value = rng.choice([-3.0, 3.0, -1.5, 1.5, 0.0, -0.0, np.nan, 7.0], size=n)
    value[::5] = rng.normal(size=value[::5].size)
    value[rows == 7] = np.nan
    got = kernels.smallest_abs(K, rows, value)
    order = np.lexsort((np.abs(value), rows))
    first = np.r_[True, rows[order][1:] != rows[order][:-1]]
    ref = np.full(K, np.inf)
    ref[rows[order][first]] = value[order][first]
    assert np.array_equal(got, ref, equal_nan=True) and np.isnan(got[7])
    assert np.isinf(got[-20:]).all()
    assert np.array_equal(np.signbit(got), np.signbit(ref))


def _random_channels(seed: int, K: int = 400, n: int = 7):
    """Stable real systems in modal form: 0-3 conjugate pairs (ζ 0.01-0.95) and real poles
    (so that rows keep different numbers of terms: padding), with tail-crossing, crossing-free
    and zero-DC-gain feedthroughs among random ones."""
    rng = np.random.default_rng(seed)
    lam = np.empty((K, n), dtype=complex)
    r = np.empty((K, n), dtype=complex)
    for i in range(K):
        pairs = int(rng.integers(0, 4))
        wn = 10.0 ** rng.uniform(-1, 3, size=n)
        zeta = rng.uniform(0.01, 0.95, size=pairs)
        p = -zeta * wn[:pairs] + 1j * wn[:pairs] * np.sqrt(1.0 - zeta**2)
        res = (rng.normal(size=pairs) + 1j * rng.normal(size=pairs)) * wn[:pairs]
        lam[i, : 2 * pairs : 2], lam[i, 1 : 2 * pairs : 2] = p, p.conj()
        r[i, : 2 * pairs : 2], r[i, 1 : 2 * pairs : 2] = res, res.conj()
        lam[i, 2 * pairs :] = -wn[pairs : n - pairs]
        r[i, 2 * pairs :] = rng.normal(size=n - 2 * pairs) * wn[pairs : n - pairs]
    D = rng.normal(size=K) * rng.choice([0.0, 0.01, 1.0], size=K)
    S = np.sum(r / lam, axis=1).real
    g = np.sqrt(batch_metrics.LEVEL_SQ_3DB)
    tail = rng.random(K) < 0.15  # D² just below the bandwidth line: the last crossing far out
    D[tail] = (-g * S / (1.0 - g) * (1.0 - 1e-9 * rng.random(K)))[tail]
    flat = rng.random(K) < 0.1  # |D| far above the dynamics: no crossing at all
    D[flat] = 1e3 * (np.abs(S) + 1.0)[flat]
    zero = rng.random(K) < 0.05  # G(0) = 0
    D[zero] = S[zero]
    return lam, r, D


def _fast_paths(lam, r, D, monkeypatch) -> list[tuple[dict, np.ndarray]]:
    """certified_fast_path fused (counted), with the grid in numpy glue, and all in numpy."""
    calls = []
    fm_grid = kernels.fm_grid

    def counted(*args):
        calls.append(fm_grid(*args))
        return calls[-1]

    level = batch_metrics.LEVEL_SQ_3DB
    monkeypatch.setattr(kernels, "fm_grid", counted)
    out = [batch_metrics.certified_fast_path(lam, r, D, level)]
    assert len(calls) == 1 and calls[0] is not None  # the fused path ran
    monkeypatch.setattr(kernels, "fm_grid", lambda *args: None)
    out.append(batch_metrics.certified_fast_path(lam, r, D, level))
    monkeypatch.setattr(kernels, "fm_grid", fm_grid)
    with kernels.enabled(False, modal=True):
        out.append(batch_metrics.certified_fast_path(lam, r, D, level))
    for res, failed in out[1:]:
        assert np.array_equal(failed, out[0][1])
        for key in res:
            assert np.array_equal(out[0][0][key], res[key], equal_nan=True), key
    return out


def test_fused_channel_metrics_are_bit_identical(monkeypatch) -> None:
    """kernels.pair_terms/fm_grid/fm_peaks/fm_first_last/fm_cross_step (the terms, the grid, its
    certificates, both Newton refinements in C) against the numpy glue and the numpy path: real
    closed loops of the sweep engine and random systems with padding, no crossing, zero DC gain
    and tail crossings."""
    ev, values = _sweep_case(5, 300)
    m = ev.matrices(values)
    stack = modal.ModalStack(m["A"])
    ok = np.flatnonzero(stack.stable & stack.modal_ok)
    for row in (ev.rows["x_p"], ev.rows["x_R"]):
        r = stack.residues(m["b"], m["C"][:, row, :], ok)
        (res, _), *_ = _fast_paths(stack.lam[ok], r, m["d"][ok, row], monkeypatch)
        assert np.isfinite(res["bandwidth_hz"]).sum() > 200 and res["has_peak"].sum() > 100
    lam, r, D = _random_channels(11)
    (res, failed), *_ = _fast_paths(lam, r, D, monkeypatch)
    sel, valid, local = modal.pair_terms(lam)
    assert not valid.all()  # padded terms
    ref = (np.take_along_axis(lam, sel, axis=1), np.take_along_axis(r, sel, axis=1), valid, local)
    *_, (lam_k, r_k) = kernels.pair_terms(lam, lam, r)
    assert _equal((lam_k, r_k, *kernels.pair_terms(lam)[1:3]), ref)
    assert np.isinf(res["bandwidth_hz"]).sum() > 10  # no crossing
    assert np.isnan(res["bandwidth_hz"]).sum() > 5  # zero DC gain
    w_last = 3e3 * np.abs(lam).max(axis=1)  # the grid's last point, in rad/s
    assert (2.0 * np.pi * res["upper_bandwidth_hz"] > w_last).sum() > 10  # crossings in the tail
    assert res["has_peak"].sum() > 50 and not failed.all()
    growing = kernels._growing
    monkeypatch.setattr(kernels, "_growing", lambda attempt, cap: growing(attempt, 1))
    (grown, _), *_ = _fast_paths(lam, r, D, monkeypatch)  # outputs too small: retried
    assert _equal(grown.values(), res.values())
    monkeypatch.setattr(kernels, "_growing", growing)
    rng = np.random.default_rng(4)  # real poles only (no local modes), and no crossing at all
    lam = -(10.0 ** rng.uniform(-1, 3, size=(50, 5))) + 0j
    (res, _), *_ = _fast_paths(
        lam, rng.normal(size=(50, 5)) * lam, rng.normal(size=50), monkeypatch
    )
    assert modal.pair_terms(lam)[2].shape[1] == 0 and res["has_peak"].any()
    (res, _), *_ = _fast_paths(lam, np.zeros_like(lam), np.ones(50), monkeypatch)
    assert np.isinf(res["bandwidth_hz"]).all() and not res["has_peak"].any()
