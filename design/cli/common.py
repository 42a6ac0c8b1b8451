"""Argument helpers shared by the commands: parameters, designs, structures."""

from __future__ import annotations

import argparse
import math

from swashlab.design.cli.arguments import add_parameter_set
from swashlab.design.cli.numbers import add_at_argument, add_number
from swashlab.design.loop.controller import (
    DESIGN_ALIASES,
    FEEDBACK_ACTUATORS,
    SCA_LAWS,
    ControllerParameters,
    ControllerStructure,
)
from swashlab.design.loop.design import Design
from swashlab.models import thesis
from swashlab.models.errors import BadInput
from swashlab.models.parameter_files import file_overrides
from swashlab.models.parameters import PlantParameters, parse_assignments
from swashlab.models.reads import check_overrides

__all__ = [
    "add_at_argument",
    "add_design_arguments",
    "add_design_options",
    "add_param_arguments",
    "args_design",
    "design_values",
    "infer_structure",
    "parse_design",
    "plant_overrides",
    "study_variables",
]


def add_param_arguments(parser: argparse.ArgumentParser) -> None:
    """``--param NAME=VALUE`` (repeatable), ``--params FILE`` and ``--json``."""
    add_parameter_set(parser)
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def add_design_arguments(parser: argparse.ArgumentParser) -> None:
    """``--design``, ``--sca``, ``--feedback-actuator`` and ``--servo-damping``."""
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
        choices=SCA_LAWS,
        help="SCA law (default: inferred from the gains given)",
    )
    parser.add_argument(
        "--feedback-actuator",
        choices=FEEDBACK_ACTUATORS,
        help="rotor feedback actuator (default: servo when f2_f1 > 0)",
    )
    add_number(
        parser,
        "--servo-damping",
        "damping_ratio",
        "servo damping ratio of eq. 4.3 (thesis as printed: 7)",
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
            raise BadInput(f"--design {item!r}: expected NAME=VALUE")
        target = DESIGN_ALIASES.get(name, name)
        try:
            value = float(value_text)
        except ValueError:
            raise BadInput(f"--design {name}: {value_text.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise BadInput(f"--design {name}: must be finite, got {value_text.strip()}")
        if target in PlantParameters.names():
            plant[target] = value
        elif target in known:
            controller[target] = value
        else:
            raise BadInput(f"--design {name}: unknown design variable")
    return plant, controller


def infer_structure(args: argparse.Namespace, controller: dict[str, float]) -> ControllerStructure:
    """The structure ``--sca``/``--feedback-actuator`` give, else the one the gains imply."""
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


def plant_overrides(
    args: argparse.Namespace, kind: str | None = None, exclude: tuple[str, ...] = ()
) -> dict[str, float]:
    """The ``--params FILE`` values (those model ``kind`` reads, default ``args.kind``; not
    ``exclude``, a study's design variables), then the ``--param`` assignments over them."""
    path = getattr(args, "params", None)
    kind = kind if kind is not None else getattr(args, "kind", None)
    from_file = file_overrides(path, kind=kind, exclude=exclude) if path else {}
    return {**from_file, **parse_assignments(getattr(args, "param", []))}


def study_variables(record: object) -> tuple[str, ...]:
    """The parameter names of a study record's design variables (aliases resolved): what a
    ``--params`` file does not change in that study's design."""
    study = record.get("study") if isinstance(record, dict) else None
    variables = study.get("variables") if isinstance(study, dict) else None
    names = [v.get("name") for v in variables or () if isinstance(v, dict)]
    return tuple(DESIGN_ALIASES.get(n, n) for n in names if isinstance(n, str))


def add_design_options(parser: argparse.ArgumentParser) -> None:
    """Every option of one design: ``--param``, ``--json`` and the design's own."""
    add_param_arguments(parser)
    add_design_arguments(parser)


def design_values(
    args: argparse.Namespace, exclude: tuple[str, ...] = ()
) -> tuple[dict[str, float], dict[str, float]]:
    """(plant values, controller values) of ``--params`` (not ``exclude``), ``--param``,
    ``--design`` and ``--servo-damping``.

    ``--design`` wins over ``--param`` for a plant parameter given by both.
    """
    plant_design, controller = parse_design(args.design)
    plant = {**plant_overrides(args, exclude=exclude), **plant_design}
    if args.servo_damping is not None:
        controller["servo_damping_ratio"] = args.servo_damping
    return plant, controller


def args_design(args: argparse.Namespace) -> Design:
    """The design the options give, on the thesis's datasheet for the rest."""
    plant, values = design_values(args)
    check_overrides(args.kind, plant)
    params = thesis(**plant)
    controller = ControllerParameters.default(**values)
    return Design(args.kind, params, infer_structure(args, values), controller)
