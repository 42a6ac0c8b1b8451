"""Time-domain identification of the nonlinear 1-mass model from a noisy log (a 1 cm step, then
a chirp): multiple shooting recovers the parameters and the 95 % intervals cover the truth in
18–20 of 20 seeded repetitions. Short logs keep it fast; the 30 s / 1 kHz timing is in
``benchmarks/bench_identify.py``."""

import numpy as np
import pytest

from swashlab.design.identify.response import plant_free
from swashlab.design.identify.time_domain import TimeProblem
from swashlab.models import nonlinear_model, thesis
from swashlab.models.simulation import InputSignal, simulate

BASE = thesis()
TRUE = {"layshaft_ratio": 0.27, "lever_b": 1.48}
RATE_HZ, DURATION_S, SIGMA_M = 500.0, 0.6, 2e-5


def _log():
    t = np.arange(int(DURATION_S * RATE_HZ) + 1) / RATE_HZ
    step = 0.01 * 0.5 * (1 + np.tanh(40 * (t - 0.05))) * (t < 0.3)  # 1 cm step and back
    chirp_t = np.clip(t - 0.3, 0.0, None)
    chirp = 0.003 * np.sin(2 * np.pi * (2.0 + 15.0 * chirp_t) * chirp_t) * (t >= 0.3)
    return t, step + chirp, np.full(t.size, -5e3)


@pytest.fixture(scope="module")
def problem():
    free = (
        plant_free("layshaft_ratio", 0.05, 1.0, None, True, BASE),
        plant_free("lever_b", 1.3, 1.7, None, True, BASE),
    )
    t, _, _ = _log()
    return TimeProblem("1mass", "nonlinear", BASE, free, 1 / RATE_HZ, t.size, interval=25)


def test_the_shooting_simulation_matches_cvodes(problem):
    # an independent integrator (CVODES BDF, tight tolerances) on a 2 Hz sine under 5 kN
    t = np.arange(int(DURATION_S * RATE_HZ) + 1) / RATE_HZ
    x_i = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    theta = np.log(list(TRUE.values()))
    ours = problem.simulate(theta, x_i, np.full(t.size, -5e3))
    ref = simulate(
        nonlinear_model("1mass"),
        BASE.replace(**TRUE),
        t,
        {"x_i": InputSignal(0.0, 0.005, 2.0), "F_ext": InputSignal(-5e3)},
        initial_input={"F_ext": -5e3},
    )["x_p"]
    # RK4 at 2 ms with linearly interpolated inputs: 2.3 µm measured on a 7.5 mm response,
    # a quarter of the test logs' 20 µm noise at most
    assert np.abs(ours - ref).max() < 5e-6, np.abs(ours - ref).max()


def test_intervals_cover_the_truth_in_18_to_20_of_20(problem):
    t, x_i, f_ext = _log()
    truth = problem.simulate(np.log(list(TRUE.values())), x_i, f_ext)
    covered = dict.fromkeys(TRUE, 0)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        fit = problem.fit(x_i, f_ext, truth + SIGMA_M * rng.standard_normal(t.size), SIGMA_M)
        assert fit.status == "Solve_Succeeded", fit.status
        for name, value in TRUE.items():
            low, high = fit.intervals[name]
            covered[name] += low <= value <= high
            assert fit.values[name] == pytest.approx(value, rel=0.01)
    assert all(18 <= c <= 20 for c in covered.values()), covered


def test_the_command_line_fits_a_log_file_and_writes_a_datasheet(problem, tmp_path, capsys):
    from swashlab.design.cli import main
    from swashlab.models.parameter_files import read_parameter_file

    t, x_i, f_ext = _log()
    x_p = problem.simulate(np.log(list(TRUE.values())), x_i, f_ext)
    x_p = x_p + SIGMA_M * np.random.default_rng(99).standard_normal(t.size)
    rows = "\n".join(
        f"{a:.6f},{b * 1e3:.9f},{c * 1e3:.9f},{d:.3f}"
        for a, b, c, d in zip(t, x_i, x_p, f_ext, strict=True)
    )
    (tmp_path / "log.csv").write_text("t_s,x_i_mm,x_p_mm,F_ext_n\n" + rows + "\n")
    (tmp_path / "id.toml").write_text(
        '[identify]\nname = "log"\nseed = 1\n[model]\nkind = "1mass"\nhydraulics = "nonlinear"\n'
        '[data]\nlog = "log.csv"\nsigma_position_m = 2e-5\ninterval = 25\n'
        '[[free]]\nname = "layshaft_ratio"\nlow = 0.05\nhigh = 1.0\n'
        '[[free]]\nname = "lever_b"\nlow = 1.3\nhigh = 1.7\n'
    )
    out = tmp_path / "out"
    assert main(["identify", str(tmp_path / "id.toml"), "--out", str(out)]) == 0
    assert "Solve_Succeeded" in capsys.readouterr().out
    sheet = read_parameter_file(out / "parameters.toml")
    for name, value in TRUE.items():
        low, high = sheet.entries[name].interval
        assert low <= value <= high, (name, low, high)
        assert sheet.entries[name].source.startswith("identified from log.csv (sha256 ")


def test_assembled_jacobians_equal_automatic_differentiation(problem):
    # the solver's hand-assembled sparse Jacobians (per-interval Runge–Kutta sensitivities)
    # against CasADi's AD of the same residuals and constraints, at a random point
    rng = np.random.default_rng(3)
    t, x_i, f_ext = _log()
    n_x = problem.system.x.shape[0]
    w = np.r_[np.log([0.2, 1.45]), rng.standard_normal(n_x * (problem.intervals + 1))]
    u = problem._blocks(problem._inputs(x_i, f_ext))
    p = np.r_[rng.standard_normal(t.size) * 1e-3, u.ravel(order="F"), SIGMA_M]
    jr, jr_ad, jg, jg_ad = problem.jacobian_check(w, p)
    np.testing.assert_allclose(jr, jr_ad, rtol=1e-9, atol=1e-9 * np.abs(jr_ad).max())
    np.testing.assert_allclose(jg, jg_ad, rtol=1e-9, atol=1e-9 * np.abs(jg_ad).max())


def test_time_domain_gradient_matches_central_differences(problem):
    # d/dθ of ½‖r‖² through the single-shooting run (the sensitivities behind the intervals,
    # the initial equilibrium moving with θ), against central differences
    _, x_i, f_ext = _log()
    theta = np.log([0.25, 1.5])
    data = problem.simulate(np.log(list(TRUE.values())), x_i, f_ext)

    def objective(th):
        r = (problem.simulate(th, x_i, f_ext) - data)[1:] / SIGMA_M
        return 0.5 * r @ r

    y, jac = problem.sensitivities(theta, x_i, f_ext)
    grad = jac.T @ ((y - data[1:]) / SIGMA_M) / SIGMA_M
    h = 1e-6
    fd = [(objective(theta + h * e) - objective(theta - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(grad, fd, rtol=1e-5)


def test_each_ipopt_iteration_of_a_start_is_told_to_progress(problem):
    """A long log's start runs for a minute: its iterations reach the progress (issue 14), the
    count equals IPOPT's and the last cost is the fit's objective."""
    from swashlab.design.progress import Progress

    class Recorder(Progress):
        def __init__(self) -> None:
            self.steps: list[dict] = []
            self.notes: list[str] = []

        def step(self, done, state=None, **shown):
            self.steps.append({"done": done, **shown})

        def note(self, text):
            self.notes.append(text)

    t, x_i, f_ext = _log()
    truth = problem.simulate(np.log(list(TRUE.values())), x_i, f_ext)
    noisy = truth + SIGMA_M * np.random.default_rng(3).standard_normal(t.size)
    recorder = Recorder()
    fit = problem.fit(x_i, f_ext, noisy, SIGMA_M, starts=2, seed=1, progress=recorder)
    for i in (1, 2):
        mine = [s for s in recorder.steps if s["start"].endswith(f"start {i} of 2")]
        assert [s["iteration"] for s in mine] == list(range(1, len(mine) + 1))
        assert all(s["done"] == i - 1 for s in mine)
        (line,) = [n for n in recorder.notes if f"ipopt start {i} of 2" in n]
        assert f", {len(mine) - 1} iterations," in line  # IPOPT counts from iteration 0
    # the last iteration's cost of each start is the cost its line reports (IPOPT's objective)
    for i in (1, 2):
        last = [s for s in recorder.steps if s["start"].endswith(f"start {i} of 2")][-1]["cost"]
        (line,) = [n for n in recorder.notes if f"ipopt start {i} of 2" in n]
        assert last == pytest.approx(float(line.split("cost ")[1].split()[0]), rel=1e-5)
    # and the best one is half the chi-square of the fitted model's single-shooting run
    residual = (problem.simulate(np.log(list(fit.values.values())), x_i, f_ext) - noisy) / SIGMA_M
    costs = [s["cost"] for s in recorder.steps]
    assert min(costs) == pytest.approx(0.5 * float(np.sum(residual**2)), rel=1e-4)
