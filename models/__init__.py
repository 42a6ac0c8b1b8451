"""Plant models of the swashplate flight control actuators (FCAs).

- :mod:`.parameters`: the datasheet-like parameter set and its default, :func:`thesis`;
- :mod:`.plants`: CasADi factories for the 1-, 2- and 3-mass models, linear and nonlinear;
- :mod:`.linear`: linear models as CasADi functions of the parameters, numeric state spaces;
- :mod:`.simulation`: time simulation with CasADi's integrators;
- :mod:`.kinematics`: pilot inputs, FCA displacements and swashplate attitude.

``swashlab.models`` never imports ``swashlab.design``.
"""

from .linear import LinearModel, StateSpaceData
from .parameters import PlantParameters, parameter_info, thesis
from .plants import KINDS, build, linear_model, nonlinear_model
from .simulation import InputSignal, Simulation, equilibrium, simulate
from .system import Signal, SymbolicSystem

__all__ = [
    "KINDS",
    "InputSignal",
    "LinearModel",
    "PlantParameters",
    "Signal",
    "Simulation",
    "StateSpaceData",
    "SymbolicSystem",
    "build",
    "equilibrium",
    "linear_model",
    "nonlinear_model",
    "parameter_info",
    "simulate",
    "thesis",
]
