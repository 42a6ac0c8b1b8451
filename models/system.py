"""Symbolic systems: named, scaled CasADi ODEs and their linearisations.

A :class:`SymbolicSystem` is the one description of a plant that everything else consumes
(do-mpc's ``Model`` idea): named states with a physical unit and a numerical scale, named inputs
and outputs in SI units, the parameter vector, the right-hand side and the output map. States
are stored *scaled* (``x_si = scale * x``) so that pressures of ~1e7 Pa and displacements of
~1e-2 m sit side by side as numbers of order one; inputs, outputs and parameters stay in SI.

:meth:`SymbolicSystem.linearize` gives a :class:`~swashlab.models.linear.LinearModel` whose
A, B, C, D are CasADi functions of the parameters (exact Jacobians), so optimisers can
differentiate through them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca

from .errors import BadInput
from .parameters import PlantParameters

if TYPE_CHECKING:
    from .linear import LinearModel

__all__ = ["ParameterSymbols", "Signal", "Sym", "SymbolicSystem", "parameter_symbols"]

Sym = type[ca.SX] | type[ca.MX]


@dataclass(frozen=True)
class Signal:
    """A named signal: unit of its SI value, meaning, and numerical scale for states."""

    name: str
    unit: str
    description: str
    scale: float = 1.0


class ParameterSymbols:
    """Attribute access to the symbolic parameter vector (``P.piston_area`` is an SX/MX)."""

    def __init__(self, vector: ca.SX | ca.MX) -> None:
        self.vector = vector
        for index, name in enumerate(PlantParameters.names()):
            setattr(self, name, vector[index])


def parameter_symbols(sym: Sym = ca.SX) -> ParameterSymbols:
    """A fresh symbolic parameter vector in :meth:`PlantParameters.names` order."""
    return ParameterSymbols(sym.sym("p", len(PlantParameters.names())))


@dataclass(frozen=True, eq=False)
class SymbolicSystem:
    """``dx/dt = rhs(x, u, p)``, ``y = out(x, u, p)`` with scaled states ``x``.

    Attributes
    ----------
    x, u, p:
        Symbolic state (scaled), input (SI) and parameter (SI) vectors; ``p`` is laid out as
        ``parameter_names`` (the plant's datasheet, then any controller parameters).
    rhs:
        Time derivative of the scaled state [1/s].
    y:
        Outputs in SI units.
    """

    name: str
    states: tuple[Signal, ...]
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    x: ca.SX | ca.MX
    u: ca.SX | ca.MX
    p: ca.SX | ca.MX
    rhs: ca.SX | ca.MX
    y: ca.SX | ca.MX
    parameter_names: tuple[str, ...] = PlantParameters.names()

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise ValueError naming the first shape or name that is inconsistent."""
        for label, vector, signals in (
            ("x", self.x, self.states),
            ("u", self.u, self.inputs),
            ("rhs", self.rhs, self.states),
            ("y", self.y, self.outputs),
        ):
            if vector.shape != (len(signals), 1):
                raise BadInput(
                    f"{self.name}: {label} has shape {vector.shape}, expected ({len(signals)}, 1)"
                )
        if self.p.shape != (len(self.parameter_names), 1):
            raise BadInput(
                f"{self.name}: p has shape {self.p.shape}, "
                f"expected ({len(self.parameter_names)}, 1)"
            )
        for group in (self.states, self.inputs, self.outputs):
            names = [s.name for s in group]
            duplicate = next((n for n in names if names.count(n) > 1), None)
            if duplicate:
                raise BadInput(f"{self.name}: signal name {duplicate!r} appears twice")

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.outputs)

    @property
    def state_scales(self) -> list[float]:
        return [s.scale for s in self.states]

    def index(self, group: str, name: str) -> int:
        """Position of signal ``name`` in ``group`` ('states', 'inputs' or 'outputs')."""
        names = [s.name for s in getattr(self, group)]
        if name not in names:
            raise BadInput(f"{self.name}: no {group[:-1]} named {name!r}; have {names}")
        return names.index(name)

    @cached_property
    def _functions(self) -> tuple[ca.Function, ca.Function]:
        args = [self.x, self.u, self.p]
        f = ca.Function(f"{self.name}_f", args, [self.rhs], ["x", "u", "p"], ["xdot"])
        h = ca.Function(f"{self.name}_h", args, [self.y], ["x", "u", "p"], ["y"])
        return f, h

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi functions ``f(x, u, p) -> xdot`` and ``h(x, u, p) -> y`` (built once)."""
        return self._functions

    def linearize(
        self,
        x0: Sequence[float] | ca.DM | None = None,
        u0: Sequence[float] | ca.DM | None = None,
    ) -> LinearModel:
        """Exact Jacobian linearisation at (x0, u0) (default: all zeros), symbolic in p."""
        from .linear import LinearModel

        x0 = ca.DM.zeros(self.x.shape) if x0 is None else ca.DM(x0)
        u0 = ca.DM.zeros(self.u.shape) if u0 is None else ca.DM(u0)
        jac = [
            ca.jacobian(self.rhs, self.x),
            ca.jacobian(self.rhs, self.u),
            ca.jacobian(self.y, self.x),
            ca.jacobian(self.y, self.u),
        ]
        at_point = ca.Function("at", [self.x, self.u, self.p], jac)
        p = type(self.p).sym("p", self.p.shape[0])
        a, b, c, d = at_point(x0, u0, p)
        function = ca.Function(f"{self.name}_abcd", [p], [a, b, c, d], ["p"], ["A", "B", "C", "D"])
        return LinearModel(
            name=self.name,
            states=self.states,
            inputs=self.inputs,
            outputs=self.outputs,
            abcd=function,
            parameter_names=self.parameter_names,
        )
