"""What one design is: a plant kind and its parameters, a control structure and its values.

Every evaluator, optimiser and report takes a :class:`Design`; it lives in the loop layer because
it is nothing but the controlled loop's inputs (no metric is computed here).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swashlab.design.loop.architecture import controlled_linear_model
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import PlantParameters
from swashlab.models.linear import StateSpaceData
from swashlab.models.plants import PlantKind, rotor_output
from swashlab.models.reads import check_parameters

__all__ = ["Design"]


@dataclass(frozen=True)
class Design:
    """What is evaluated: plant kind and parameters, control structure and values."""

    kind: PlantKind
    params: PlantParameters
    structure: ControllerStructure = field(default_factory=ControllerStructure)
    controller: ControllerParameters = field(default_factory=ControllerParameters.default)

    def __post_init__(self) -> None:
        check_parameters(self.kind, self.params)

    def state_space(self, *, break_at_valve: bool = False) -> StateSpaceData:
        """The numeric closed loop, or the loop broken at the valve for the margins."""
        model = controlled_linear_model(self.kind, self.structure, break_at_valve=break_at_valve)
        return model.numeric(self.params, self.controller.vector())

    @property
    def rotor_output(self) -> str:
        """The output the rotor's bandwidth is read on (the cylinder's for the 1-mass model)."""
        return rotor_output(self.kind)
