"""Argument helpers shared by the commands: parameters, designs, structures."""

from __future__ import annotations

import argparse
import math

from swashlab.design.loop.controller import (
    DESIGN_ALIASES,
    ControllerParameters,
    ControllerStructure,
)
from swashlab.models.parameters import PlantParameters, parse_assignments


def add_param_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a plant parameter (see `swashlab model show`)",
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def add_design_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--design",
        default="",
        metavar="K_ls=..,K_P=..,K_I=..,f2_f1=..",
        help="design values; aliases "
        + ", ".join(DESIGN_ALIASES)
        + ", or any controller parameter name",
    )
    parser.add_argument(
        "--sca",
        choices=("none", "P", "PI", "PID"),
        default=None,
        help="SCA law (default: inferred from the gains given)",
    )
    parser.add_argument(
        "--feedback-actuator",
        choices=("none", "servo", "ideal"),
        default=None,
        help="rotor feedback actuator (default: servo when f2_f1 > 0)",
    )
    parser.add_argument(
        "--servo-damping",
        type=float,
        default=None,
        help="servo damping ratio of eq. 4.3 (thesis as printed: 7)",
    )


def parse_design(text: str) -> tuple[dict[str, float], dict[str, float]]:
    """``K_ls=0.5,K_P=1`` -> (plant overrides, controller overrides); errors name the item."""
    plant: dict[str, float] = {}
    controller: dict[str, float] = {}
    known = set(ControllerParameters.names())
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value_text = item.partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--design {item!r}: expected NAME=VALUE")
        target = DESIGN_ALIASES.get(name, name)
        try:
            value = float(value_text)
        except ValueError:
            raise ValueError(f"--design {name}: {value_text.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"--design {name}: must be finite, got {value_text.strip()}")
        if target in PlantParameters.names():
            plant[target] = value
        elif target in known:
            controller[target] = value
        else:
            raise ValueError(f"--design {name}: unknown design variable")
    return plant, controller


def infer_structure(args: argparse.Namespace, controller: dict[str, float]) -> ControllerStructure:
    sca = args.sca
    if sca is None:
        sca = "none"
        if controller.get("sca_kp"):
            sca = "P"
        if controller.get("sca_ki"):
            sca = "PI"
        if controller.get("sca_kd"):
            sca = "PID"
    feedback = args.feedback_actuator
    if feedback is None:
        feedback = "servo" if controller.get("f2_f1", 0.0) > 0 else "none"
    return ControllerStructure(
        sca=sca,
        feedback_actuator=feedback,
        rotor_velocity_feedback=bool(controller.get("rotor_velocity_gain")),
        pressure_feedback=bool(controller.get("pressure_feedback_gain")),
    )


def plant_overrides(args: argparse.Namespace) -> dict[str, float]:
    return parse_assignments(args.param)
