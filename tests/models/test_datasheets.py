"""The plant's and the rig's datasheets are one mechanism (``ParameterSet`` with
:func:`positive`/:func:`nonnegative` fields): the same lines, signs, checks and messages."""

from __future__ import annotations

import math

import pytest

from swashlab.models.errors import BadInput
from swashlab.models.parameters import ParameterInfo, parameter_info, thesis
from swashlab.models.rig import RigParameters, rig_parameter_info

# The fields that may be zero: dampers, leakage, friction, null opening and the 1-mass load
# spring (docs/parameters.md); every other plant value must be > 0.
MAY_BE_ZERO = {
    "blade_damping",
    "internal_leakage",
    "one_mass_load_damping",
    "one_mass_load_stiffness",
    "piston_coulomb_friction",
    "piston_viscous_friction",
    "rotor_damping",
    "swashplate_damping",
    "valve_null_opening",
}


def test_datasheet_lines_and_signs():
    lines = {i.name: i for i in parameter_info()}
    assert len(lines) == 33
    assert lines["supply_pressure"] == ParameterInfo(
        "supply_pressure",
        "Pa",
        "supply pressure P_S (absolute)",
        "thesis 1.1.2: 20.7 MPa",
        True,
        False,
    )
    assert {n for n, i in lines.items() if i.nonneg} == MAY_BE_ZERO
    assert all(i.positive != i.nonneg for i in lines.values())
    rig = rig_parameter_info()
    assert [i.name for i in rig] == [
        "pump_zero_flow_pressure",
        "pump_full_flow_pressure",
        "supply_volume",
        "cavitation_pressure",
    ]
    assert [i.unit for i in rig] == ["Pa", "Pa", "m³", "Pa"] and all(i.positive for i in rig)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: thesis(rotor_damping=-1.0),
            "parameter rotor_damping: must be >= 0 N·s/m, got -1.0",
        ),
        (lambda: thesis(rotor_damping=0.0), None),
        (lambda: thesis(rotor_mass=0.0), "parameter rotor_mass: must be > 0 kg, got 0.0"),
        (lambda: thesis(piston_area=math.inf), "parameter piston_area: must be finite, got inf"),
        (
            lambda: thesis(supply_pressure=1e5),
            "parameter supply_pressure: must exceed tank_pressure (100000.0 Pa), got 100000.0",
        ),
        (
            lambda: RigParameters.thesis(supply_volume=0.0),
            "parameter supply_volume: must be > 0 m³, got 0.0",
        ),
        (
            lambda: RigParameters.thesis(cavitation_pressure=math.nan),
            "parameter cavitation_pressure: must be finite, got nan",
        ),
        (
            lambda: RigParameters.thesis(pump_zero_flow_pressure=20e6),
            "parameter pump_zero_flow_pressure: must exceed pump_full_flow_pressure "
            "(20100000.0 Pa), got 20000000.0",
        ),
        (
            lambda: RigParameters.thesis(pump_flow=1.0),
            "parameter pump_flow: unknown rig parameter name",
        ),
    ],
)
def test_plant_and_rig_are_checked_alike(build, message):
    if message is None:
        assert build().rotor_damping == 0.0
        return
    with pytest.raises(BadInput) as error:
        build()
    assert str(error.value) == message
