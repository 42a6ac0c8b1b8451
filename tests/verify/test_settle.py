"""The verification's settle: the residue bound on the linear loop, and its fallback."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from swashlab.design.analysis.evaluation import evaluate
from swashlab.design.study.run import design_from_dict
from swashlab.design.verify import nonlinear as nl
from swashlab.models.extraction import fundamental
from swashlab.models.rig import RigParameters

BEST = json.loads((Path(__file__).parent / "best_design.json").read_text())
DESIGN = design_from_dict(BEST["design"])


@pytest.mark.parametrize("ratio", [0.25, 1.0, 1.5])
def test_after_the_settle_the_fit_of_the_linear_loop_is_within_the_tolerance(ratio):
    ev = evaluate(DESIGN)
    f = ratio * ev.channels["x_R"].bandwidth_hz
    settle = nl.transient_settle(DESIGN, "x_i", ("x_R",), (f,), 3)
    # the slowest-mode rule waits 3 s (a 0.39 1/s SCA-integrator mode); its residue is tiny
    assert nl.settle_time(ev.poles.values) == 3.0 and settle < 1.0
    ss = DESIGN.state_space()
    a, b, c, d = ss.channel("x_R", "x_i")
    # an independent linear simulation from rest (scipy lsim, 5 kHz) and the exact G(jω)
    end = settle + 3 / f
    t = np.linspace(0.0, end, round(end * 5000) + 1)
    lti = signal.StateSpace(a, np.reshape(b, (-1, 1)), np.reshape(c, (1, -1)), [[d]])
    _, y, _ = signal.lsim(lti, np.sin(2 * np.pi * f * t), t)
    fit = fundamental(t, y, f, settle_s=settle)
    g = c @ np.linalg.solve(2j * np.pi * f * np.eye(a.shape[0]) - a, b) + d
    assert fit.cycles == 3
    # R·sin(ωt + φ) has the phasor R·e^{jφ}: the response to sin(ωt) is G itself
    assert abs(fit.phasor - g) / abs(g) <= 2 * nl.SETTLE_TOLERANCE


def test_a_linear_point_agrees_with_the_three_second_rule_and_a_saturated_one_falls_back():
    ev = evaluate(DESIGN)
    channel = ev.channels["x_R"]
    one, _ = nl._rigs(DESIGN, RigParameters.thesis(), ev.poles.values)
    settle = nl.Settle(DESIGN, "x_i", nl.USAGE_OUTPUTS, nl.SWEEP_PERIODS, 3.0)
    for ratio, saturates in ((0.85, False), (1.2, True)):
        f = ratio * channel.bandwidth_hz
        fast, _ = nl._sine_point(one, "x_R", 0.01, f, channel.dc_gain, settle)
        slow, _ = nl._sine_point(one, "x_R", 0.01, f, channel.dc_gain, 3.0)
        if saturates:  # run again with the fallback: exactly the 3 s rule's numbers
            assert fast == slow
        else:
            assert settle(f) < 1.0
            assert fast[0] == pytest.approx(slow[0], abs=2e-3)  # dB
            assert fast[1] == pytest.approx(slow[1], abs=1e-2)  # deg
