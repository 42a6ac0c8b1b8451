"""Frequency responses of the controlled FCA as CasADi expressions of the design variables.

CasADi has no complex numbers, so G(jω) = C (jωI − A)⁻¹ B + D comes from the real system
``[[−A, −ωI], [ωI, −A]]·[x_r; x_i] = [B; 0]`` (then G = C x_r + D + j·C x_i), solved by a
numeric LU inside the expression graph (``casadi.solve(..., "lapacklu")``): exact first and
second derivatives without the enormous symbolic factorisation an SX solve would create.

Design variables are physical values (the plant's or the controller's parameters named in the
study); everything else stays at its base value. Derivatives of the *metrics* — the −3 dB
frequency, which is an implicit function of the design, and the resonant peak — follow from the
implicit function theorem and the envelope theorem (:func:`bandwidth_gradient`,
:func:`peak_gradient`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters
from swashlab.models.errors import BadInput
from swashlab.models.plants import PlantKind

__all__ = ["SymbolicDesign", "bandwidth_gradient", "peak_gradient"]

LINEAR_SOLVER = "lapacklu"


@dataclass(eq=False)
class SymbolicDesign:
    """The closed loop's matrices as MX functions of the design vector ``z`` (physical units)."""

    kind: PlantKind
    structure: ControllerStructure
    variables: tuple[str, ...]
    params: PlantParameters
    controller: ControllerParameters
    z: ca.MX = field(init=False)

    def __post_init__(self) -> None:
        model = controlled_linear_model(self.kind, self.structure)
        broken = controlled_linear_model(self.kind, self.structure, break_at_valve=True)
        names = model.parameter_names
        unknown = [v for v in self.variables if v not in names]
        if unknown:
            raise BadInput(f"design variable {unknown[0]}: not a parameter of the model")
        base = model.parameter_vector(self.params, self.controller.vector())
        self.z = ca.MX.sym("z", len(self.variables))
        entries = [ca.MX(float(v)) for v in base]
        for i, name in enumerate(self.variables):
            entries[names.index(name)] = self.z[i]
        p = ca.vertcat(*entries)
        self._abcd = model.abcd(p)
        self._broken = broken.abcd(p)
        self._outputs = [s.name for s in model.outputs]
        self._inputs = [s.name for s in model.inputs]
        self._broken_outputs = [s.name for s in broken.outputs]
        self._broken_inputs = [s.name for s in broken.inputs]
        self.n_states = len(model.states)

    def values(self, design: Sequence[float]) -> tuple[PlantParameters, ControllerParameters]:
        """The parameter sets at design vector ``design``."""
        plant = {}
        controller = {}
        for name, value in zip(self.variables, design, strict=True):
            if name in PlantParameters.names():
                plant[name] = float(value)
            else:
                controller[name] = float(value)
        return self.params.replace(**plant), self.controller.replace(**controller)

    def _response(self, a, b, c, d, w):
        n = a.shape[0]
        eye = ca.MX.eye(n)
        big = ca.vertcat(ca.horzcat(-a, -w * eye), ca.horzcat(w * eye, -a))
        sol = ca.solve(big, ca.vertcat(b, ca.MX.zeros(n, 1)), LINEAR_SOLVER)
        return c @ sol[:n] + d, c @ sol[n:]

    def response(self, output: str, w: ca.MX, input: str = "x_i") -> tuple[ca.MX, ca.MX]:
        """(Re, Im) of G(jw) from ``input`` to ``output``; ``w`` in rad/s."""
        a, b, c, d = self._abcd
        o, i = self._outputs.index(output), self._inputs.index(input)
        return self._response(a, b[:, i], c[o, :], d[o, i], w)

    def gain_sq(self, output: str, w: ca.MX, input: str = "x_i") -> ca.MX:
        """|G(jw)|² from ``input`` to ``output``; ``w`` in rad/s."""
        re, im = self.response(output, w, input)
        return re**2 + im**2

    def dc_gain(self, output: str, input: str = "x_i") -> ca.MX:
        """Signed DC gain ``d − c A⁻¹ b`` from ``input`` to ``output``."""
        a, b, c, d = self._abcd
        o, i = self._outputs.index(output), self._inputs.index(input)
        return d[o, i] - c[o, :] @ ca.solve(a, b[:, i], LINEAR_SOLVER)

    def loop(self, w: ca.MX) -> tuple[ca.MX, ca.MX]:
        """(Re, Im) of the loop broken at the valve, L(jw) = −x_v_cmd/x_v_break."""
        a, b, c, d = self._broken
        o = self._broken_outputs.index("x_v_cmd")
        i = self._broken_inputs.index("x_v_break")
        re, im = self._response(a, b[:, i], c[o, :], d[o, i], w)
        return -re, -im

    def has_output(self, name: str) -> bool:
        """Whether the controlled model has the output ``name``."""
        return name in self._outputs


def _functions(sym: SymbolicDesign, output: str):
    w = ca.MX.sym("w")
    g2 = sym.gain_sq(output, w)
    g0 = sym.dc_gain(output) ** 2
    level = g2 / g0
    return w, level


def bandwidth_gradient(
    sym: SymbolicDesign, output: str, design: Sequence[float], bandwidth_hz: float
) -> np.ndarray:
    """d(bandwidth_hz)/d(design) by the implicit function theorem at a known crossing.

    F(w, z) = |G(jw)|²/|G(0)|² − 1/2 = 0 at the −3 dB frequency, so dw/dz = −F_z / F_w.
    """
    w, level = _functions(sym, output)
    residual = level - 10 ** (-3.0 / 10.0)
    f = ca.Function("bw_grad", [w, sym.z], [ca.jacobian(residual, w), ca.jacobian(residual, sym.z)])
    f_w, f_z = f(2 * np.pi * bandwidth_hz, design)
    return -np.array(f_z).ravel() / float(f_w) / (2 * np.pi)


def peak_gradient(
    sym: SymbolicDesign, output: str, design: Sequence[float], peak_hz: float
) -> np.ndarray:
    """d(peak_db)/d(design) by the envelope theorem: the peak frequency is stationary."""
    w, level = _functions(sym, output)
    peak_db = 10 * ca.log10(level)
    f = ca.Function("peak_grad", [w, sym.z], [ca.jacobian(peak_db, sym.z)])
    return np.array(f(2 * np.pi * peak_hz, design)).ravel()
