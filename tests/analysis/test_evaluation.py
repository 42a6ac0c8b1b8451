"""One design's evaluation against python-control on the same closed loop, and the strategies."""

import control
import numpy as np
import pytest

from swashlab.design.analysis.evaluation import Design, evaluate, evaluate_strategies
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.strategies import strategies
from swashlab.models import thesis

P = thesis()
PI_DESIGN = Design(
    "3mass",
    P,
    ControllerStructure(sca="PI", feedback_actuator="servo"),
    ControllerParameters.default(sca_kp=1.0, sca_ki=10.0, f2_f1=0.33),
)


@pytest.fixture(scope="module")
def result():
    return evaluate(PI_DESIGN)


def _siso(output):
    ss = PI_DESIGN.state_space()
    return control.ss(*ss.channel(output, "x_i"))


@pytest.mark.parametrize("output", ["x_p", "x_R"])
def test_channel_metrics_agree_with_python_control(result, output):
    sys = _siso(output)
    channel = result.channels[output]
    assert channel.dc_gain == pytest.approx(-1.5, rel=1e-9)
    # python-control's bandwidth tests the signed DC gain, so hand it -G (DC gain +1.5); its
    # own root-finder is coarser (1e-3), so check the crossing condition itself to 1e-9:
    w = 2 * np.pi * channel.bandwidth_hz
    assert abs(sys(1j * w)) == pytest.approx(1.5 * 10 ** (-3 / 20), rel=1e-9)
    assert control.bandwidth(-sys) / (2 * np.pi) == pytest.approx(channel.bandwidth_hz, rel=1e-3)
    # the peak: a dense python-control evaluation around it cannot exceed it
    f = np.linspace(0.5 * channel.peak_hz, 1.5 * channel.peak_hz, 20001)
    mag = np.abs(sys(2j * np.pi * f))
    assert 20 * np.log10(mag.max() / 1.5) == pytest.approx(channel.peak_db, abs=1e-6)
    info = control.step_info(-sys, SettlingTimeThreshold=0.02)
    assert channel.rise_time_s == pytest.approx(info["RiseTime"], rel=0.02)
    assert channel.overshoot_pct == pytest.approx(info["Overshoot"], rel=0.02)


def test_margins_agree_with_python_control(result):
    broken = PI_DESIGN.state_space(break_at_valve=True)
    a, b, c, d = broken.channel("x_v_cmd", "x_v_break")
    loop = control.ss(a, -b, c, -d)
    gm, pm, _, w_phase_crossover, w_gain_crossover = control.stability_margins(loop)[:5]
    assert result.margins.phase_margin_deg == pytest.approx(pm, rel=1e-4)
    assert result.margins.gain_margin == pytest.approx(gm, rel=1e-4)
    assert result.margins.gain_crossover_hz == pytest.approx(
        w_gain_crossover / (2 * np.pi), rel=1e-4
    )
    assert result.margins.phase_crossover_hz == pytest.approx(
        w_phase_crossover / (2 * np.pi), rel=1e-4
    )


def test_usage_agrees_with_frequency_and_step_responses(result):
    ss = PI_DESIGN.state_space()
    sys = ss.to_control()
    f = result.sine_usage.frequency_hz
    assert f == pytest.approx(result.channels["x_R"].bandwidth_hz)
    for name, peak in result.sine_usage.peaks.items():
        assert peak == pytest.approx(0.01 * abs(sys[name, "x_i"](2j * np.pi * f)), rel=1e-9)
    t = np.linspace(0, 4, 40001)
    for name, peak in result.step_usage.peaks.items():
        y = control.step_response(sys[name, "x_i"], t).outputs
        # the expm grid has 4000 points over its horizon: peaks agree to the grid's resolution
        assert peak == pytest.approx(0.01 * np.abs(y).max(), rel=0.01), name


@pytest.mark.parametrize("samples", [1, 2, 7, 1000, 4000])
def test_step_usage_equals_the_step_by_step_recursion(samples):
    """The doubling of ``step_usage`` gives the peaks of x_k = Ad x_(k-1) + Bd u stepped one
    sample at a time (the zero-order-hold discretisation built here from scipy's expm)."""
    import scipy.linalg as sla

    from swashlab.design.analysis.evaluation import step_usage, usage_signals

    for design in (PI_DESIGN, strategies("2mass", P)[3].design):
        ss = design.state_space()
        i_in = [s.name for s in ss.inputs].index("x_i")
        names = usage_signals(ss)
        rows = [[s.name for s in ss.outputs].index(k) for k in names]
        poles = np.linalg.eigvals(ss.A)
        horizon = float(np.clip(8.0 / np.min(np.abs(poles.real[poles.real < 0])), 0.2, 20.0))
        dt, n = horizon / samples, ss.A.shape[0]
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n] = ss.A * dt, ss.B[:, i_in] * dt
        phi = sla.expm(big)
        x, c, d = np.zeros(n), ss.C[rows, :], ss.D[rows, i_in] * 0.01
        reference = np.abs(d)
        for _ in range(samples):
            x = phi[:n, :n] @ x + phi[:n, n] * 0.01
            reference = np.maximum(reference, np.abs(c @ x + d))
        got = step_usage(ss, 0.01, samples=samples).peaks
        assert list(got) == names
        for name, want in zip(names, reference, strict=True):
            assert got[name] == pytest.approx(want, rel=1e-12, abs=1e-300), (samples, name)


def test_unstable_design_is_a_result_not_a_crash():
    design = Design(
        "3mass",
        P,
        ControllerStructure(feedback_actuator="servo"),
        ControllerParameters.default(f2_f1=3.0),
    )
    result = evaluate(design)
    assert result.stable is False and result.max_real_pole > 0
    assert result.channels == {} and result.margins is None
    assert result.to_dict()["stable"] is False


def test_thesis_strategies_on_the_physical_model():
    # What the physics says (docs/chapter4.md): rotor-position feedback through the valve does
    # not lift the rotor resonance to ~6 Hz; with the thesis's servo it goes unstable by
    # f2/f1 = 1, and the SCA widens the cylinder output, not the rotor's.
    results = {(s.sca, s.f2_f1): e for s, e in evaluate_strategies(strategies("3mass", P))}
    base = results[("none", 0.0)]
    assert 2.3 < base.channels["x_R"].peak_hz < 2.5 and base.channels["x_R"].peak_db > 9
    assert not results[("none", 1.0)].stable and not results[("none", 3.0)].stable
    assert results[("none", 0.33)].channels["x_R"].peak_db > base.channels["x_R"].peak_db
    for key, e in results.items():
        if e.stable:
            assert e.channels["x_R"].peak_hz < 3.0, key  # never near the claimed 6 Hz
            assert e.channels["x_R"].upper_bandwidth_hz < 5.0, key  # never beyond 15 Hz
    p_only = results[("P", 0.0)]
    assert p_only.channels["x_p"].bandwidth_hz > 2.5 * base.channels["x_p"].bandwidth_hz
    assert p_only.channels["x_R"].bandwidth_hz < 1.2 * base.channels["x_R"].bandwidth_hz
