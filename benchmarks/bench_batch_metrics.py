"""Benchmark of :func:`swashlab.design.analysis.batch_metrics.batch_frequency_metrics`.

Run from the repository root::

    python benchmarks/bench_batch_metrics.py [--samples N] [--baseline-samples M] [--seed S]

It generates N random stable 7-state "3-mass closed-loop-like" systems (a hydraulic servo:
a rotor mode at 2–4 Hz with ζ 0.05–0.3, a ~40 Hz mode, a ~300 Hz mode and a real pole near
40 rad/s), built from modal forms with a random well-conditioned similarity transform, and
times

1. the batched, certified evaluation of bandwidth + resonant peak (all N samples);
2. the loop a user would write with python-control, per sample ``control.ss``,
   ``control.frequency_response`` on 400 log-spaced points and ``control.bandwidth``, on a
   subset of M samples, extrapolated per sample;
3. a naive batched approach for reference: batched eig + residues, |G| on a fixed 400-point
   grid, bandwidth by interpolation between grid points, peak = largest grid value.

It prints µs/sample for each, the speed ratio, the batched total for N samples, and the
agreement on the subset. python-control's ``bandwidth`` brackets on its own grid and bisects,
so its bandwidth is accurate; it compares against the *signed* DC gain (inf for a negative
one), so the generated systems have DC gain +1. The 400-point grid of the baseline is coarse,
so the peak it reads off the grid is only as good as the grid spacing.

By default the systems are the real CasADi 3-mass closed loop (x_i -> x_R, the mechanical
FCA), sampled over the layshaft ratio and the rotor's blade and swashplate parameters (±30 %),
its matrices produced by ``Function.map`` of the model (the output is negated so python-control
sees the positive DC gain its ``bandwidth`` needs). ``--synthetic`` uses the generated modal
systems instead.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from swashlab.design.analysis.arrays import FloatArray as _F
from swashlab.design.analysis.batch_metrics import batch_frequency_metrics

TWO_PI = 2.0 * np.pi
T_ = TypeVar("T_")


def servo_like_systems(
    n_samples: int, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Random stable 7-state closed-loop-like systems with DC gain +1.

    Parameters
    ----------
    n_samples : int
        Number of systems N.
    seed : int, optional
        Seed of the random generator.

    Returns
    -------
    A : ndarray, shape (N, 7, 7)
        State matrices, in 1/s.
    B : ndarray, shape (N, 7)
        Input vectors.
    C : ndarray, shape (N, 7)
        Output vectors.
    D : ndarray, shape (N,)
        Feedthrough (zero).

    Notes
    -----
    ``G(s) = Σ_k w_k ω_k² (1 + α_k s/ω_k)/(s² + 2ζ_k ω_k s + ω_k²) + w_r a/(s + a)`` with
    modes at 2–4 Hz (ζ 0.05–0.3, weight 0.6–0.9), 30–50 Hz (ζ 0.05–0.3, weight 0.05–0.2),
    250–350 Hz (ζ 0.05–0.3, weight 0.02–0.1), a real pole a = 30–50 rad/s taking the rest of
    the unit DC gain, and zeros set by α_k ∈ [−0.5, 0.5]. Each term is realised in
    companion form scaled to entries of size ω_k, then ``A = T A_m T⁻¹`` with
    ``T = Q₁ diag(e^u) Q₂`` (u ∈ [−1, 1], cond(T) ≤ e²).
    """
    rng = np.random.default_rng(seed)
    N, n = n_samples, 7
    f_hz = np.stack(
        [rng.uniform(2, 4, N), rng.uniform(30, 50, N), rng.uniform(250, 350, N)], axis=1
    )
    zeta = rng.uniform(0.05, 0.3, (N, 3))
    wn = TWO_PI * f_hz
    weight = np.stack(
        [rng.uniform(0.6, 0.9, N), rng.uniform(0.05, 0.2, N), rng.uniform(0.02, 0.1, N)],
        axis=1,
    )
    alpha = rng.uniform(-0.5, 0.5, (N, 3))
    a = rng.uniform(30.0, 50.0, N)
    Am = np.zeros((N, n, n))
    Bm = np.zeros((N, n))
    Cm = np.zeros((N, n))
    for k in range(3):  # companion form scaled by diag(ω_k, 1): entries of size ω_k
        i = 2 * k
        Am[:, i, i + 1] = wn[:, k]
        Am[:, i + 1, i] = -wn[:, k]
        Am[:, i + 1, i + 1] = -2.0 * zeta[:, k] * wn[:, k]
        Bm[:, i + 1] = 1.0
        Cm[:, i] = weight[:, k] * wn[:, k]
        Cm[:, i + 1] = weight[:, k] * alpha[:, k] * wn[:, k]
    Am[:, 6, 6] = -a
    Bm[:, 6] = 1.0
    Cm[:, 6] = (1.0 - weight.sum(axis=1)) * a
    Q1, _ = np.linalg.qr(rng.standard_normal((N, n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((N, n, n)))
    T = (Q1 * np.exp(rng.uniform(-1.0, 1.0, (N, 1, n)))) @ Q2
    Ti = np.linalg.inv(T)
    A = T @ Am @ Ti
    B = np.einsum("kij,kj->ki", T, Bm)
    C = np.einsum("ki,kij->kj", Cm, Ti)
    return A, B, C, np.zeros(N)


def naive_grid_metrics(
    A: _F, B: _F, C: _F, D: _F, omega: _F, chunk: int = 2000
) -> tuple[_F, _F, _F]:
    """Batched eig + residues on a fixed grid: bandwidth (Hz), peak (dB), peak frequency (Hz).

    The bandwidth is interpolated linearly in (log ω, dB) between the grid points around the
    first point below −3 dB; the peak is the largest grid value. Accuracy is that of the grid.
    """
    N = A.shape[0]
    bw = np.full(N, np.inf)
    pk = np.zeros(N)
    pf = np.full(N, np.nan)
    s = 1j * omega
    logw = np.log(omega)
    for i0 in range(0, N, chunk):
        sl = slice(i0, min(N, i0 + chunk))
        lam, V = np.linalg.eig(A[sl])
        r = np.einsum("ki,kij->kj", C[sl], V) * np.linalg.solve(V, B[sl][:, :, None])[:, :, 0]
        dc = D[sl] - np.sum(r / lam, axis=1).real
        G = D[sl, None] + np.sum(r[:, None, :] / (s[None, :, None] - lam[:, None, :]), axis=2)
        mag_db = 20.0 * np.log10(np.abs(G) / np.abs(dc)[:, None])
        below = mag_db < -3.0
        has = below.any(axis=1)
        j = np.argmax(below, axis=1)
        k = np.flatnonzero(has & (j > 0))
        j0, j1 = j[k] - 1, j[k]
        y0, y1 = mag_db[k, j0], mag_db[k, j1]
        t = (-3.0 - y0) / (y1 - y0)
        bw_k = np.exp(logw[j0] + t * (logw[j1] - logw[j0])) / TWO_PI
        out = np.full(sl.stop - sl.start, np.inf)
        out[k] = bw_k
        bw[sl] = out
        imax = np.argmax(mag_db, axis=1)
        interior = (imax > 0) & (imax < omega.size - 1)
        pk[sl] = np.where(interior, mag_db[np.arange(imax.size), imax], 0.0)
        pf[sl] = np.where(interior, omega[imax] / TWO_PI, np.nan)
    return bw, pk, pf


def python_control_loop(A: _F, B: _F, C: _F, D: _F, omega: _F) -> tuple[_F, _F, _F]:
    """The per-sample python-control loop: bandwidth (Hz), grid peak (dB) and its frequency (Hz)."""
    import control

    N = A.shape[0]
    bw = np.empty(N)
    pk = np.empty(N)
    pf = np.empty(N)
    for i in range(N):
        sys = control.ss(A[i], B[i][:, None], C[i][None, :], D[i])
        resp = control.frequency_response(sys, omega)
        mag = np.abs(np.asarray(resp.magnitude)).ravel()
        bw[i] = control.bandwidth(sys) / TWO_PI
        dc = abs(float(np.real(control.dcgain(sys))))
        j = int(np.argmax(mag))
        pk[i] = 20.0 * np.log10(mag[j] / dc)
        pf[i] = omega[j] / TWO_PI
    return bw, pk, pf


def _rel(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    both_inf = np.isinf(a) & np.isinf(b)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.abs(a / b - 1.0)
    return float(np.max(np.where(both_inf, 0.0, d)))


def _timed(func: Callable[[], T_], repeat: int = 1) -> tuple[T_, float, float]:
    """Run ``func`` ``repeat`` times; return its last result and the best wall and CPU seconds."""
    wall, cpu = np.inf, np.inf
    for _ in range(max(1, repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        out = func()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return out, wall, cpu


def plant_systems(
    n_samples: int, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The CasADi 3-mass closed loop x_i -> -x_R at random parameters (DC gain +1.5)."""
    from swashlab.models import linear_model, thesis
    from swashlab.models.parameters import PlantParameters

    model = linear_model("3mass")
    base = thesis()
    names = PlantParameters.names()
    rng = np.random.default_rng(seed)
    p = np.repeat(np.array(base.vector())[:, None], n_samples, axis=1)
    p[names.index("layshaft_ratio")] = base.layshaft_ratio * rng.uniform(0.5, 2.0, n_samples)
    for name in (
        "blade_mass",
        "blade_stiffness",
        "blade_damping",
        "swashplate_mass",
        "swashplate_stiffness",
        "swashplate_damping",
    ):
        p[names.index(name)] *= rng.uniform(0.7, 1.3, n_samples)
    from swashlab.design.analysis.batch import sparsity_patterns, stack_sparse

    mapped = model.abcd.map(n_samples)(p)
    a, b, c, d = (
        stack_sparse(m, n_samples, pat)
        for m, pat in zip(mapped, sparsity_patterns(model.abcd), strict=True)
    )
    o = [s.name for s in model.outputs].index("x_R")
    i = [s.name for s in model.inputs].index("x_i")
    return a, b[:, :, i], -c[:, o, :], -d[:, o, i]


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=100_000, help="batched samples (1e5)")
    p.add_argument(
        "--baseline-samples", type=int, default=200, help="python-control loop subset (200)"
    )
    p.add_argument("--naive-samples", type=int, default=20_000, help="naive grid subset")
    p.add_argument("--repeat", type=int, default=1, help="best of this many batched runs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--synthetic", action="store_true", help="generated modal systems")
    args = p.parse_args(argv)
    N = args.samples
    M = min(args.baseline_samples, N)
    Nn = min(args.naive_samples, N)

    if args.synthetic:
        A, B, C, D = servo_like_systems(N, args.seed)
        what = "random stable 7-state servo-like systems (DC gain +1)"
    else:
        started = time.perf_counter()
        A, B, C, D = plant_systems(N, args.seed)
        what = (
            f"3-mass closed loops x_i -> -x_R at random parameters (matrices by "
            f"Function.map in {time.perf_counter() - started:.2f} s)"
        )
    omega = np.logspace(-1, 4, 400)  # rad/s, the baseline's 400-point grid
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{N} {what}, seed {args.seed}; {os.cpu_count()} CPUs, load average {load:.2f}")
    print("                           wall µs/sample   CPU µs/sample")

    batch_frequency_metrics(A[:200], B[:200], C[:200], D[:200])  # warm-up
    m, t_batch, c_batch = _timed(lambda: batch_frequency_metrics(A, B, C, D), args.repeat)
    print(
        f"batched certified          {t_batch / N * 1e6:14.1f} {c_batch / N * 1e6:15.1f}"
        f"   (all {N}; fallback {int(m.fallback.sum())}, unstable {int((~m.stable).sum())})"
    )
    (nb_bw, nb_pk, _), t_naive, c_naive = _timed(
        lambda: naive_grid_metrics(A[:Nn], B[:Nn], C[:Nn], D[:Nn], omega)
    )
    print(
        f"naive batched 400-pt grid  {t_naive / Nn * 1e6:14.1f} {c_naive / Nn * 1e6:15.1f}"
        f"   (first {Nn})"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (pc_bw, pc_pk, pc_pf), t_loop, c_loop = _timed(
            lambda: python_control_loop(A[:M], B[:M], C[:M], D[:M], omega)
        )
    print(
        f"python-control loop        {t_loop / M * 1e6:14.1f} {c_loop / M * 1e6:15.1f}"
        f"   (first {M}, extrapolated)"
    )
    print(
        f"speed ratio python-control loop / batched: {t_loop / M / (t_batch / N):.0f}x wall, "
        f"{c_loop / M / (c_batch / N):.0f}x CPU"
    )
    print(
        f"total for {N} samples: batched {t_batch:.2f} s wall ({c_batch:.2f} s CPU); "
        f"python-control loop ~{t_loop / M * N:.0f} s"
    )

    sub = slice(0, M)
    print(f"agreement on the first {M} samples:")
    print(
        f"  bandwidth, max rel. diff vs python-control bandwidth:  "
        f"{_rel(m.bandwidth_hz[sub], pc_bw):.2e}"
    )
    print(
        f"  peak level, max diff vs python-control 400-pt grid:    "
        f"{np.max(np.abs(m.peak_db[sub] - pc_pk)):.3f} dB (the grid reads low: "
        f"batched − grid ≥ {np.min(m.peak_db[sub] - pc_pk):.1e} dB)"
    )
    print(
        f"  peak frequency, max rel. diff vs 400-pt grid:          "
        f"{_rel(m.peak_hz[sub], pc_pf):.2e} (grid step {np.log(omega[1] / omega[0]):.2e})"
    )
    nsub = slice(0, Nn)
    print(
        f"  naive 400-pt batched, first {Nn}: bandwidth max rel. diff "
        f"{_rel(m.bandwidth_hz[nsub], nb_bw):.2e}, "
        f"peak max diff {np.max(np.abs(m.peak_db[nsub] - nb_pk)):.3f} dB"
    )
    print(
        f"upper bandwidth > bandwidth (a resonance back above −3 dB) in "
        f"{int(np.sum(m.upper_bandwidth_hz > m.bandwidth_hz))} of {N} samples"
    )


if __name__ == "__main__":
    main()
