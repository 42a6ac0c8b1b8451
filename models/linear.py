"""Linear models: A, B, C, D as CasADi functions of the parameters, with named signals.

States are scaled (see :mod:`.system`): a state matrix handed out here is already well
conditioned (cond(A) < 1e8 for every shipped model, where raw SI matrices reach ~1e17 and
python-control silently returns wrong margins). Inputs and outputs are in SI units, so transfer
functions such as x_p/x_i are dimensionless and independent of the state scaling.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import BadInput
from .parameters import PlantParameters
from .system import Signal

__all__ = ["LinearModel", "StateSpaceData"]


@dataclass(frozen=True)
class StateSpaceData:
    """Numeric state-space matrices with their signal names (states scaled, I/O in SI)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[Signal, ...]
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]

    def channel(self, output: str, input: str) -> tuple[np.ndarray, ...]:
        """SISO (A, b, c, d) from ``input`` to ``output`` by signal name."""
        i = _find(self.inputs, input, "input")
        o = _find(self.outputs, output, "output")
        return self.A, self.B[:, i], self.C[o, :], float(self.D[o, i])

    def frequency_response(self, frequency_hz: np.ndarray) -> np.ndarray:
        """G(j·2π·f) for every output/input pair, shape (n_out, n_in, n_freq)."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        n = self.A.shape[0]
        out = np.empty((self.C.shape[0], self.B.shape[1], f.size), dtype=complex)
        for k, fk in enumerate(f):
            x = np.linalg.solve(2j * np.pi * fk * np.eye(n) - self.A, self.B)
            out[:, :, k] = self.C @ x + self.D
        return out

    def dc_gain(self) -> np.ndarray:
        """G(0) = D − C·A⁻¹·B, shape (n_out, n_in)."""
        return self.D - self.C @ np.linalg.solve(self.A, self.B)

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def to_control(self):
        """This system as a :class:`control.StateSpace` with named states, inputs and outputs."""
        import control

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=[s.name for s in self.states],
            inputs=[s.name for s in self.inputs],
            outputs=[s.name for s in self.outputs],
        )


def _find(signals: tuple[Signal, ...], name: str, group: str) -> int:
    names = [s.name for s in signals]
    if name not in names:
        raise BadInput(f"{group} {name!r}: unknown; expected one of {', '.join(names)}")
    return names.index(name)


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear plant whose matrices are CasADi functions of the parameter vector.

    ``abcd(p) -> (A, B, C, D)`` accepts numeric values, SX or MX, so the same object serves
    numeric evaluation, batched evaluation (``abcd.map(N)``) and exact derivatives.
    """

    name: str
    states: tuple[Signal, ...]
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    abcd: ca.Function
    parameter_names: tuple[str, ...] = PlantParameters.names()

    def parameter_vector(self, params: PlantParameters, *extra: Sequence[float]) -> np.ndarray:
        """The numeric parameter vector: the plant's datasheet, then ``extra`` values in order."""
        vector = np.concatenate([params.vector(), *[np.asarray(e, float) for e in extra]])
        if vector.size != len(self.parameter_names):
            raise BadInput(
                f"{self.name}: {vector.size} parameter values for {len(self.parameter_names)}"
            )
        return vector

    def numeric(self, params: PlantParameters, *extra: Sequence[float]) -> StateSpaceData:
        """The matrices at ``params`` (and any controller values ``extra``) as numpy arrays."""
        p = self.parameter_vector(params, *extra)
        a, b, c, d = (np.array(m, dtype=float) for m in self.abcd(p))
        return StateSpaceData(a, b, c, d, self.states, self.inputs, self.outputs)

    def to_control(self, params: PlantParameters, *extra: Sequence[float]):
        """A :class:`control.StateSpace` at ``params`` (named signals)."""
        return self.numeric(params, *extra).to_control()
