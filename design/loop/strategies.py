"""The thesis's chapter-4 strategies (table 4.1) evaluated on the physically derived model.

Table 4.1 lists f2/f1 = 0 ("no control"), 0.33 ("cylinder dominant"), 1 ("equally dominant")
and a "Strategy 3" whose ratio the thesis omits (a stray "3" follows the table): swashlab uses
f2/f1 = 3 for it (erratum 11). The thesis gives no SCA gain values either; the P and PI variants
use K_P = 1 and K_I = 10 1/s (assumed, modest: the P gain doubles the cylinder's loop gain).
The feedback actuator is the thesis's servo of eq. 4.3 (literal ζ = 7 by default).
"""

from __future__ import annotations

from dataclasses import dataclass

from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.design import Design
from swashlab.models import PlantParameters
from swashlab.models.plants import PlantKind

__all__ = ["FEEDBACK_RATIOS", "SCA_VARIANTS", "Strategy", "strategies"]

FEEDBACK_RATIOS: dict[str, float] = {
    "no control": 0.0,
    "strategy 1 (cylinder dominant)": 0.33,
    "strategy 2 (equally dominant)": 1.0,
    "strategy 3 (ratio omitted in the thesis; 3 assumed)": 3.0,
}
SCA_VARIANTS: dict[str, dict[str, float]] = {
    "none": {},
    "P": {"sca_kp": 1.0},
    "PI": {"sca_kp": 1.0, "sca_ki": 10.0},
}


@dataclass(frozen=True)
class Strategy:
    """One row of table 4.1: its name, SCA variant, f2/f1 and the design it stands for."""

    name: str
    sca: str
    f2_f1: float
    design: Design


def strategies(
    kind: PlantKind,
    params: PlantParameters,
    controller: ControllerParameters | None = None,
    *,
    feedback_actuator: str = "servo",
) -> list[Strategy]:
    """Every (f2/f1 strategy) x (SCA none/P/PI) combination as a :class:`Design`."""
    base = controller or ControllerParameters.default()
    out = []
    for sca, gains in SCA_VARIANTS.items():
        for name, ratio in FEEDBACK_RATIOS.items():
            structure = ControllerStructure(
                sca=sca, feedback_actuator=feedback_actuator if ratio > 0 else "none"
            )
            q = base.replace(f2_f1=ratio, **gains)
            out.append(Strategy(name, sca, ratio, Design(kind, params, structure, q)))
    return out
