"""The bench's frequency response x_p/x_i of a model structure, symbolic in its free parameters.

A structure is a plant kind, its free parameters (plant datasheet names or addition parameter
names) and the additions. The closed loop is built from the open-loop plant P = x_p/x_v and the
lever law x_v = K_ls·L·(−b·x_i − a·x_p)/(a + b), with L the in-loop valve lag (1 without it)::

    G = −(b·K)·L·P / (1 + (a·K)·L·P),   K = K_ls/(a + b)

which equals the closed-loop linear model when L = 1 (a test checks). The response is divided
by the nominal steady-state gain −b/a of the base set (what the bench's "relative to the
steady-state gain" means), and the outside-the-loop additions multiply it. Phases are taken per
factor (each in (−180°, 180°]), so a delay adds ωτ without wrapping.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from swashlab.design.identify.additions import ADDITIONS, FreeParameter, out_of_loop_response
from swashlab.models.parameters import PlantParameters, parameter_info
from swashlab.models.plants import PlantKind, linear_model

__all__ = ["FreeParameter", "Structure", "plant_free"]


@dataclass(frozen=True, eq=False)
class Structure:
    """A model structure to fit: plant kind, base set, free parameters, additions."""

    kind: PlantKind
    base: PlantParameters
    free: tuple[FreeParameter, ...]
    additions: tuple[str, ...]

    @property
    def label(self) -> str:
        return "+".join(self.additions) or "none"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.free)

    @property
    def in_loop(self) -> bool:
        return any(ADDITIONS[a].in_loop for a in self.additions)

    def theta0(self) -> np.ndarray:
        return np.array([p.to_theta(p.initial) for p in self.free])

    def theta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = zip(*(p.theta_bounds() for p in self.free), strict=True)
        return np.array(lo), np.array(hi)

    def values(self, theta: Sequence[float]) -> dict[str, float]:
        return {p.name: p.from_theta(t) for p, t in zip(self.free, theta, strict=True)}

    def plant(self, theta: Sequence[float]) -> PlantParameters:
        """The base set with the fitted plant values of ``theta``."""
        plant_names = set(PlantParameters.names())
        return self.base.replace(
            **{k: v for k, v in self.values(theta).items() if k in plant_names}
        )

    @cached_property
    def function(self) -> ca.Function:
        """``bode(theta, omega) -> [amplitude_db, phase_lag_deg]`` at one ω [rad/s]."""
        theta = ca.SX.sym("theta", len(self.free))
        omega = ca.SX.sym("omega")
        values = {}
        for i, p in enumerate(self.free):
            values[p.name] = ca.exp(theta[i]) if p.log else theta[i] * p.scale
        names = PlantParameters.names()
        p_vec = ca.SX(self.base.vector())
        for name, value in values.items():
            if name in names:
                p_vec[names.index(name)] = value
        for addition in self.additions:
            for parameter in ADDITIONS[addition].parameters:
                if parameter.name not in values:
                    values[parameter.name] = ca.SX(parameter.initial)
        model = linear_model(self.kind, "open")
        a_mat, b_mat, c_mat, d_mat = model.abcd(p_vec)
        i_v = [s.name for s in model.inputs].index("x_v")
        o_p = [s.name for s in model.outputs].index("x_p")
        b_col, c_row, d_val = b_mat[:, i_v], c_mat[o_p, :], d_mat[o_p, i_v]
        n = a_mat.shape[0]
        eye = ca.SX.eye(n)
        big = ca.blockcat([[-a_mat, -omega * eye], [omega * eye, -a_mat]])
        x = ca.solve(big, ca.vertcat(b_col, ca.SX.zeros(n, 1)))
        p_re = ca.mtimes(c_row, x[:n]) + d_val
        p_im = ca.mtimes(c_row, x[n:])
        if "valve_lag" in self.additions:
            wt = omega * values["valve_lag_s"]
            l_re, l_im = 1.0 / (1.0 + wt**2), -wt / (1.0 + wt**2)
            p_re, p_im = l_re * p_re - l_im * p_im, l_re * p_im + l_im * p_re
        lever_a, lever_b = p_vec[names.index("lever_a")], p_vec[names.index("lever_b")]
        gain = p_vec[names.index("layshaft_ratio")] / (lever_a + lever_b)
        num_re, num_im = -lever_b * gain * p_re, -lever_b * gain * p_im
        den_re, den_im = 1.0 + lever_a * gain * p_re, lever_a * gain * p_im
        den2 = den_re**2 + den_im**2
        g_re = (num_re * den_re + num_im * den_im) / den2
        g_im = (num_im * den_re - num_re * den_im) / den2
        reference = -self.base.lever_b / self.base.lever_a
        g_re, g_im = g_re / reference, g_im / reference
        amplitude = 10.0 * ca.log10(g_re**2 + g_im**2)
        lag = -ca.atan2(g_im, g_re) * 180.0 / ca.pi
        for addition in self.additions:
            if not ADDITIONS[addition].in_loop:
                da, dl = out_of_loop_response(addition, omega, values)
                amplitude, lag = amplitude + da, lag + dl
        return ca.Function(
            f"bode_{self.label.replace('+', '_')}",
            [theta, omega],
            [ca.vertcat(amplitude, lag)],
            ["theta", "omega"],
            ["bode"],
        )

    def bode(self, theta: Sequence[float], frequency_hz: Sequence[float]) -> np.ndarray:
        """(amplitude dB, phase lag deg) at each frequency, shape (2, n)."""
        f = np.atleast_1d(np.asarray(frequency_hz, float))
        mapped = self.function.map(f.size)
        return np.array(mapped(np.asarray(theta, float), 2.0 * np.pi * f))


def plant_free(
    name: str, low: float, high: float, initial: float | None, log: bool, base: PlantParameters
) -> FreeParameter:
    units = {info.name: info.unit for info in parameter_info()}
    start = getattr(base, name) if initial is None else initial
    start = min(max(start, low), high)
    return FreeParameter(name, units[name], low, high, start, log)
