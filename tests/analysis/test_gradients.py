"""Exact CasADi derivatives of the bandwidth and the resonant peak against finite differences."""

import numpy as np
import pytest

from swashlab.design.analysis import metrics
from swashlab.design.analysis.evaluation import Design
from swashlab.design.analysis.symbolic import SymbolicDesign, bandwidth_gradient, peak_gradient
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis

STRUCTURE = ControllerStructure(sca="PI", feedback_actuator="servo")
VARIABLES = ("layshaft_ratio", "sca_kp", "sca_ki", "f2_f1")
LOW, HIGH = np.array([0.08, 0.0, 0.5, 0.0]), np.array([0.3, 2.0, 20.0, 0.6])
P, Q = thesis(), ControllerParameters.default()


def _exact(sym, z, output):
    p, q = sym.values(z)
    ss = Design("3mass", p, STRUCTURE, q).state_space()
    a, b, c, d = ss.channel(output, "x_i")
    return metrics.bandwidth_hz(a, b, c, d), metrics.resonant_peak(a, b, c, d)


def _designs(sym, count=3, seed=11):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        z = LOW + rng.uniform(size=4) * (HIGH - LOW)
        bw, peak = _exact(sym, z, "x_R")
        if np.isfinite(bw) and peak.exists:
            out.append((z, bw, peak))
    return out


@pytest.fixture(scope="module")
def sym():
    return SymbolicDesign("3mass", STRUCTURE, VARIABLES, P, Q)


@pytest.mark.parametrize("k", range(3))
def test_bandwidth_and_peak_gradients_match_central_differences(sym, k):
    # Central differences with a step of 1e-5 of each variable's range: truncation ~1e-10 and
    # rounding ~1e-13/1e-5 = 1e-8 relative, so 1e-5 relative agreement is a real check of the
    # implicit-function (bandwidth) and envelope-theorem (peak) derivatives. Components far
    # below the gradient's largest are compared relative to that largest.
    z, bw, peak = _designs(sym)[k]
    g_bw = bandwidth_gradient(sym, "x_R", z, bw)
    g_pk = peak_gradient(sym, "x_R", z, peak.frequency_hz)
    fd_bw, fd_pk = np.empty(4), np.empty(4)
    for i in range(4):
        h = 1e-5 * (HIGH[i] - LOW[i])
        up, down = z.copy(), z.copy()
        up[i] += h
        down[i] -= h
        (b1, p1), (b0, p0) = _exact(sym, up, "x_R"), _exact(sym, down, "x_R")
        fd_bw[i] = (b1 - b0) / (2 * h)
        fd_pk[i] = (p1.magnitude_db - p0.magnitude_db) / (2 * h)
    for exact, fd, label in ((g_bw, fd_bw, "bandwidth"), (g_pk, fd_pk, "peak")):
        scale = np.maximum(np.abs(fd), 1e-3 * np.abs(fd).max())
        err = np.abs(exact - fd) / scale
        assert np.all(err < 1e-5), (label, z, exact, fd, err)
