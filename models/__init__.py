"""Plant models of the swashplate flight control actuators (FCAs).

- :mod:`.parameters`: the datasheet-like parameter set and its default, :func:`thesis`;
- :mod:`.plants`: CasADi factories for the 1-, 2- and 3-mass models, linear and nonlinear;
- :mod:`.linear`: linear models as CasADi functions of the parameters, numeric state spaces;
- :mod:`.simulation`: time simulation with CasADi's integrators;
- :mod:`.kinematics`: pilot inputs, FCA displacements and swashplate attitude;
- :mod:`.errors`: the errors reported to the user (:class:`SwashlabError` and its kinds);
- :mod:`.units`: unit factors and the models' state scales;
- :mod:`.atomic`: the one atomic file writer (design's records build on it).

``swashlab.models`` never imports ``swashlab.design``.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .errors import BadInput, NotFound, PlanChanged, SwashlabError
    from .linear import LinearModel, StateSpaceData
    from .parameters import PlantParameters, parameter_info, thesis
    from .plants import KINDS, build, linear_model, nonlinear_model
    from .simulation import InputSignal, Simulation, equilibrium, simulate
    from .system import Signal, SymbolicSystem

_EXPORTS = {
    "BadInput": ".errors",
    "NotFound": ".errors",
    "PlanChanged": ".errors",
    "SwashlabError": ".errors",
    "LinearModel": ".linear",
    "StateSpaceData": ".linear",
    "PlantParameters": ".parameters",
    "parameter_info": ".parameters",
    "thesis": ".parameters",
    "KINDS": ".plants",
    "build": ".plants",
    "linear_model": ".plants",
    "nonlinear_model": ".plants",
    "InputSignal": ".simulation",
    "Simulation": ".simulation",
    "equilibrium": ".simulation",
    "simulate": ".simulation",
    "Signal": ".system",
    "SymbolicSystem": ".system",
}
"""Exported name -> its module, imported on first use (PEP 562): ``swashlab.models.errors``
and ``swashlab --help`` then load no CasADi or NumPy."""


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = [
    "KINDS",
    "BadInput",
    "InputSignal",
    "LinearModel",
    "NotFound",
    "PlanChanged",
    "PlantParameters",
    "Signal",
    "Simulation",
    "StateSpaceData",
    "SwashlabError",
    "SymbolicSystem",
    "build",
    "equilibrium",
    "linear_model",
    "nonlinear_model",
    "parameter_info",
    "simulate",
    "thesis",
]
