"""The verification's BDF order: chosen from the loop's modes, and as accurate as order 2."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from swashlab.design.analysis.evaluation import evaluate
from swashlab.design.study.run import design_from_dict
from swashlab.design.verify import nonlinear as nl
from swashlab.models import linear_model, thesis
from swashlab.models.extraction import response
from swashlab.models.rig import RigParameters
from swashlab.models.runs import BDF_STABILITY_DEG, Waveform, bdf_max_order

BEST = json.loads((Path(__file__).parent / "best_design.json").read_text())
DESIGN = design_from_dict(BEST["design"])
EV = evaluate(DESIGN)


def _pair(zeta: float, omega: float = 1e3) -> np.ndarray:
    return omega * np.array(
        [-zeta + 1j * math.sqrt(1 - zeta**2), -zeta - 1j * math.sqrt(1 - zeta**2)]
    )


def test_the_stability_wedges_are_those_of_the_bdf_boundary_locus():
    # BDF-k's stability boundary z(θ) = Σ_j (1 − e^{−iθ})^j / j; A(α) is its narrowest angle
    # from the negative real axis in the left half-plane
    theta = np.linspace(1e-4, 2 * np.pi - 1e-4, 100_001)
    w = 1 - np.exp(-1j * theta)
    for k, alpha in BDF_STABILITY_DEG.items():
        z = sum(w**j / j for j in range(1, k + 1))
        left = z.real < 0
        exact = np.degrees(np.arctan2(np.abs(z.imag[left]), -z.real[left])).min()
        assert alpha == pytest.approx(exact, abs=0.01) and alpha <= exact


def test_the_order_follows_the_widest_stable_mode():
    assert bdf_max_order(np.array([-1.0, -1e4])) == 5  # real modes
    assert bdf_max_order(_pair(math.cos(math.radians(60.0)))) == 4
    assert bdf_max_order(_pair(math.cos(math.radians(85.0)))) == 3
    assert bdf_max_order(_pair(math.cos(math.radians(85.8)))) == 2  # within the margin
    assert bdf_max_order(np.r_[_pair(0.9), 2.0 + 5j, 2.0 - 5j]) == 5  # unstable: not stiff
    # the bench FCAs' lightly damped modes (86.1°) keep order 2; the main study's best design,
    # whose pressure feedback damps them (84.9°), gets order 3
    for kind in ("1mass", "3mass"):
        assert bdf_max_order(np.linalg.eigvals(linear_model(kind).numeric(thesis()).A)) == 2
    assert bdf_max_order(EV.poles.values) == 3


ONE, _ = nl._rigs(DESIGN, RigParameters.thesis(), EV.poles.values)
ORDER2 = dataclasses.replace(ONE, max_order=2)


def test_small_signal_sine_tests_of_the_design_rig_equal_the_linear_loop():
    # 0.1 mm pilot on the design's rig at order 3: the extraction equals the linear loop
    # (evaluated at the rig's supply pressure) within 0.05 dB and 0.5°
    assert ONE.max_order == 3
    f_lin = EV.channels["x_R"].bandwidth_hz
    settle = nl.Settle(DESIGN, "x_i", nl.USAGE_OUTPUTS, nl.SWEEP_PERIODS, 3.0)
    for ratio in (0.25, 1.0, 1.5):
        f = ratio * f_lin
        result = ONE.run(settle(f) + 3 / f, {"F.x_i": Waveform(0.0, 1e-4, f)})
        assert result.ok, result.reason
        supply = float(result["P_S"][0])
        at_supply = dataclasses.replace(
            DESIGN, params=DESIGN.params.replace(supply_pressure=supply)
        )
        a, b, c, d = at_supply.state_space().channel("x_R", "x_i")
        g = complex(c @ np.linalg.solve(2j * np.pi * f * np.eye(a.shape[0]) - a, b) + d)
        h = response(result.time, result["F.x_R"], result.inputs["F.x_i"], f, settle_s=settle(f))
        assert 20 * math.log10(abs(h) / abs(g)) == pytest.approx(0.0, abs=0.05), ratio
        assert math.degrees(np.angle(h / g)) == pytest.approx(0.0, abs=0.5), ratio


@pytest.mark.parametrize(
    ("waves", "input_name", "output", "periods"),
    [
        ({"F.x_i": Waveform(0.0, 0.01, 1.2 * 4.0666)}, "F.x_i", "F.x_R", 3),  # spool saturated
        ({"F.F_ext": Waveform(-5e3, -1e3, 4.0666)}, "F.F_ext", "F.x_p", 4),  # end stop, cavitation
    ],
)
def test_order_3_gives_the_numbers_of_order_2_on_the_hard_runs(waves, input_name, output, periods):
    # the two runs that took most of the verification's integrator steps, on its horizon (the
    # 3 s fallback settle and the fitted cycles)
    f = next(iter(waves.values())).frequency_hz
    fits = []
    for rig in (ONE, ORDER2):
        result = rig.run(3.0 + periods / f, waves)
        assert result.ok, result.reason
        fits.append(
            response(result.time, result[output], result.inputs[input_name], f, settle_s=3.0)
        )
    fast, slow = fits
    assert 20 * math.log10(abs(fast) / abs(slow)) == pytest.approx(0.0, abs=0.01)  # dB
    assert math.degrees(np.angle(fast / slow)) == pytest.approx(0.0, abs=0.05)  # deg
