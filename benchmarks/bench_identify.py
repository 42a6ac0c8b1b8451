"""Frequency-domain identification: CasADi + IPOPT (exact derivatives) vs scipy least_squares.

The problem is the shipped bench fit (K_ls, b and a delay on LOW_F, MID_F, HIGH_F). The
baseline is what a user would write: ``scipy.optimize.least_squares`` with finite differences
over a python-control model (``linear_model("1mass").to_control`` and
``control.frequency_response``), on the same weighted residuals from the same start. Reported:
the time of one fit (one start), of the whole shipped file (6 candidates × 6 starts), and the
two optima. Then the time-domain fit of a 30 s log sampled at 1 kHz (nonlinear 1-mass model,
a 1 cm step then a 0.2–8 Hz chirp under 5 kN, 20 µm noise; K_ls and b free): multiple shooting
with 50-sample intervals, IPOPT with a Gauss–Newton Hessian, steps compiled to C; then three
starts, and K_ls, b with a Padé delay. The baseline of the time domain is scipy
``least_squares`` with finite differences over a python-control ``nlsys`` of the same model
(LSODA): one simulation of the 30 s log takes minutes, so it runs on the log's first
``--baseline-seconds`` (default 1 s), with ours on the same samples (``--skip-time-domain``
to omit all of it).

    python benchmarks/bench_identify.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import control
import numpy as np
from scipy.optimize import least_squares

from swashlab.design.identify import run as identify_run
from swashlab.design.identify.fit import BodeProblem
from swashlab.design.identify.response import Structure
from swashlab.models import linear_model, thesis

STUDY = Path(__file__).resolve().parents[1] / "studies" / "identify-bench.toml"


def _best(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--skip-time-domain", action="store_true")
    parser.add_argument(
        "--baseline-seconds",
        type=float,
        default=1.0,
        help="log length of the time-domain scipy baseline (0: skip; 30 s takes hours)",
    )
    args = parser.parse_args()

    spec, _, _, base, fit_data, _ = identify_run.prepare(STUDY)
    additions = ("delay",)
    free = identify_run._free_parameters(spec, additions, base)
    data = identify_run._data_vector(spec, fit_data)

    def casadi_fit():
        problem = BodeProblem(Structure("1mass", base, free, additions), fit_data.frequency_hz)
        return problem.fit(data, starts=1)

    def casadi_warm():
        return warm.fit(data, starts=1)

    warm = BodeProblem(Structure("1mass", base, free, additions), fit_data.frequency_hz)
    t_cold, fit = _best(casadi_fit, args.repeat)
    t_warm, _ = _best(casadi_warm, args.repeat)
    t_file, _ = _best(lambda: identify_run.identify(STUDY), max(1, args.repeat // 2))

    f = fit_data.frequency_hz
    omega = 2 * np.pi * f
    model = linear_model("1mass")

    def residual(z):
        plant = thesis(layshaft_ratio=np.exp(z[0]), lever_b=np.exp(z[1]))
        sys = model.to_control(plant)[0, 0]
        response = control.frequency_response(sys, omega)
        g = np.asarray(response.complex).ravel() / -1.5 * np.exp(-1j * omega * z[2] * 0.05)
        amp = 20 * np.log10(np.abs(g))
        lag = -np.degrees(np.angle(g))
        return np.r_[(amp - fit_data.amplitude_db) / 0.1, (lag - fit_data.phase_lag_deg) / 1.0]

    z0 = np.array([np.log(base.layshaft_ratio), np.log(base.lever_b), 0.005 / 0.05])

    def scipy_fit():
        return least_squares(residual, z0, method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12)

    t_scipy, ref = _best(scipy_fit, args.repeat)
    print("frequency-domain fit (K_ls, b, delay; 3 Bode points), best of", args.repeat)
    print(f"  CasADi + IPOPT, build + 1 start : {1e3 * t_cold:8.1f} ms  status {fit.status}")
    print(f"  CasADi + IPOPT, 1 start (built) : {1e3 * t_warm:8.1f} ms")
    print(f"  whole identify-bench.toml       : {1e3 * t_file:8.1f} ms  (6 candidates x 6 starts)")
    print(f"  scipy least_squares + FD + ctrl : {1e3 * t_scipy:8.1f} ms  ({ref.nfev} evaluations)")
    ours = [fit.values["layshaft_ratio"], fit.values["lever_b"], fit.values["delay_s"]]
    theirs = [np.exp(ref.x[0]), np.exp(ref.x[1]), ref.x[2] * 0.05]
    print("  optimum (K_ls, b, delay_s) CasADi:", np.array2string(np.array(ours), precision=7))
    print("  optimum (K_ls, b, delay_s) scipy :", np.array2string(np.array(theirs), precision=7))
    if not args.skip_time_domain:
        _time_domain(args.baseline_seconds)


def _bench_log(duration_s: float, rate_hz: float = 1000.0):
    """The benchmark log's inputs: a 1 cm step, then a 0.2–8 Hz chirp, under 5 kN."""
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    chirp_t = np.clip(t - 5.0, 0.0, None)
    x_i = 0.005 * (1 + np.tanh(24 * (t - 0.3))) * (t < 5) + (t >= 5) * 0.005 * np.sin(
        2 * np.pi * (0.2 + 7.8 * chirp_t / 50.0) * chirp_t
    )
    return t, x_i, np.full(t.size, -5e3)


def _time_domain(baseline_s: float) -> None:
    from swashlab.design.identify.additions import ADDITIONS
    from swashlab.design.identify.response import plant_free
    from swashlab.design.identify.time_domain import TimeProblem

    base = thesis()
    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, base),
        plant_free("lever_b", 1.3, 1.7, None, True, base),
    )
    rate = 1000.0
    t, x_i, f_ext = _bench_log(30.0, rate)
    start = time.perf_counter()
    problem = TimeProblem("1mass", "nonlinear", base, free, 1 / rate, t.size, interval=50)
    truth = problem.simulate(np.log([0.27, 1.48]), x_i, f_ext)
    x_p = truth + 2e-5 * np.random.default_rng(0).standard_normal(t.size)
    t_sim = time.perf_counter() - start
    start = time.perf_counter()
    _ = problem.solver
    t_build = time.perf_counter() - start
    start = time.perf_counter()
    fit = problem.fit(x_i, f_ext, x_p, 2e-5)
    t_fit = time.perf_counter() - start
    start = time.perf_counter()
    multi = problem.fit(x_i, f_ext, x_p, 2e-5, starts=3, seed=1)
    t_multi = time.perf_counter() - start
    print("time-domain fit, 30 s log at 1 kHz (30001 samples, 600 shooting intervals)")
    print(f"  compile steps + synthetic log      : {t_sim:8.1f} s")
    print(f"  build the NLP (IPOPT)              : {t_build:8.1f} s")
    print(f"  fit (IPOPT, {fit.iterations} iterations)         : {t_fit:8.1f} s  {fit.status}")
    print(f"  total                              : {t_sim + t_build + t_fit:8.1f} s  (target 60 s)")
    print("  values:", {k: round(v, 6) for k, v in fit.values.items()}, "(true 0.27, 1.48)")
    print(f"  3 starts (built)                   : {t_multi:8.1f} s  {multi.start_statuses}")

    delay = ADDITIONS["delay"].parameters[0]
    start = time.perf_counter()
    with_delay = TimeProblem(
        "1mass", "nonlinear", base, (*free, delay), 1 / rate, t.size, 50, additions=("delay",)
    )
    theta = np.r_[np.log([0.27, 1.48]), 0.012 / delay.scale]
    x_pd = with_delay.simulate(theta, x_i, f_ext)
    x_pd = x_pd + 2e-5 * np.random.default_rng(1).standard_normal(t.size)
    fit_d = with_delay.fit(x_i, f_ext, x_pd, 2e-5)
    t_delay = time.perf_counter() - start
    print(f"  K_ls, b + Padé delay, compile+fit  : {t_delay:8.1f} s  {fit_d.status}")
    rounded = {k: round(float(v), 6) for k, v in fit_d.values.items()}
    print("  values:", rounded, "(true 0.27, 1.48, 0.012)")
    if baseline_s > 0:
        _baseline(base, free, baseline_s, rate)


def _baseline(base, free, seconds: float, rate: float) -> None:
    """scipy least_squares + finite differences over a python-control ``nlsys`` of the same
    nonlinear model (LSODA, rtol 1e-7), against ours, on the log's first ``seconds``."""
    from swashlab.design.identify.time_domain import TimeProblem
    from swashlab.models.plants import build
    from swashlab.models.simulation import equilibrium

    t, x_i, f_ext = _bench_log(seconds, rate)
    ours = TimeProblem("1mass", "nonlinear", base, free, 1 / rate, t.size, interval=50)
    x_p = ours.simulate(np.log([0.27, 1.48]), x_i, f_ext)
    x_p = x_p + 2e-5 * np.random.default_rng(0).standard_normal(t.size)
    start = time.perf_counter()
    fit = ours.fit(x_i, f_ext, x_p, 2e-5)
    t_ours = time.perf_counter() - start
    system = build("1mass", loop="closed", hydraulics="nonlinear")
    rhs, _ = system.functions()
    index = system.index("states", "x_p")
    scale = system.states[index].scale
    io = control.nlsys(
        lambda _t, x, u, par: np.array(rhs(x, u, par["p"])).ravel(),
        lambda _t, x, u, par: x[index : index + 1] * scale,
        states=system.x.shape[0],
        inputs=system.u.shape[0],
        outputs=1,
        params={"p": base.vector()},
    )
    inputs = np.vstack([x_i, f_ext, np.zeros(t.size)])
    calls = [0]

    def residual(z):
        calls[0] += 1
        plant = base.replace(layshaft_ratio=np.exp(z[0]), lever_b=np.exp(z[1]))
        x0 = equilibrium(system, plant, inputs[:, 0])
        out = control.input_output_response(
            io,
            t,
            inputs,
            x0,
            params={"p": plant.vector()},
            solve_ivp_method="LSODA",
            solve_ivp_kwargs={"rtol": 1e-7, "atol": 1e-9},
        )
        return (np.asarray(out.outputs).ravel() - x_p) / 2e-5

    start = time.perf_counter()
    z0 = np.log([base.layshaft_ratio, base.lever_b])
    ref = least_squares(residual, z0, method="trf", xtol=1e-10, ftol=1e-10)
    t_ref = time.perf_counter() - start
    print(f"baseline on the same log's first {seconds:g} s ({t.size} samples)")
    print(f"  CasADi multiple shooting + IPOPT   : {t_ours:8.1f} s  {fit.status}")
    print(f"  scipy least_squares + FD + nlsys   : {t_ref:8.1f} s  ({calls[0]} simulations)")
    print(f"  ratio baseline / ours              : {t_ref / t_ours:8.1f}")
    print("  ours :", {k: round(v, 6) for k, v in fit.values.items()})
    theirs = {k: round(float(v), 6) for k, v in zip(fit.values, np.exp(ref.x), strict=True)}
    print("  scipy:", theirs)


if __name__ == "__main__":
    main()
