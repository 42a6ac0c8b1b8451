"""``swashlab kinematics``: pilot inputs <-> FCA displacements <-> swashplate attitude."""

from __future__ import annotations

import argparse
import math

from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import print_json, table
from swashlab.design.limits import stroke_range
from swashlab.models.errors import BadInput
from swashlab.models.kinematics import (
    SwashplateGeometry,
    fca_displacements_to_pilot,
    pilot_to_fca_displacements,
    swashplate_attitude,
)
from swashlab.models.parameters import thesis

__all__ = ["DESCRIPTION", "register"]

DESCRIPTION = (
    "Pilot inputs are the 'd' of thesis table 1.3 in metres of FCA travel; "
    "FCA displacements are forward, left, right in metres (+ extends)."
)
"""The command's ``--help`` text."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab kinematics`` to the command parsers ``sub``."""
    parser = sub.add_parser(
        "kinematics",
        help="FCA displacements and swashplate angles from pilot inputs, or angles from FCAs",
        description=DESCRIPTION,
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--col", type=float, metavar="M", help="collective [m]")
    source.add_argument(
        "--fca",
        type=float,
        nargs=3,
        metavar=("D1", "D2", "D3"),
        help="forward, left, right FCA displacements [m]",
    )
    parser.add_argument("--lon", type=float, metavar="M", help="longitudinal cyclic [m]")
    parser.add_argument("--lat", type=float, metavar="M", help="lateral cyclic [m]")
    add_number(parser, "--side", "side_m", "swashplate side length [m]", default=0.6)
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.set_defaults(run=_run)


def _within_stroke(flag: str, values: list[float], stroke_m: float) -> None:
    """One line naming ``flag`` and the range if a value is not finite or beyond the stroke."""
    for value in values:
        stroke_range(stroke_m).check(flag, value)


def _check_inputs(args: argparse.Namespace) -> None:
    """The flags against their physical ranges, before any kinematics is computed."""
    stroke = thesis().piston_half_stroke
    if args.fca is not None:
        _within_stroke("--fca", list(args.fca), stroke)
    for name in ("col", "lon", "lat"):
        value = getattr(args, name)
        if value is not None:
            _within_stroke(f"--{name}", [value], stroke)


def _run(args: argparse.Namespace) -> int:
    _check_inputs(args)
    geometry = SwashplateGeometry(side_length=args.side)
    stroke_m = thesis().piston_half_stroke
    if args.fca is not None:
        if args.lon is not None or args.lat is not None:
            raise BadInput("--lon/--lat: give either pilot inputs (--col --lon --lat) or --fca")
        displacements = list(args.fca)
        col, lon, lat = fca_displacements_to_pilot(displacements, geometry)
    else:
        col, lon, lat = args.col, args.lon or 0.0, args.lat or 0.0
        displacements = [float(d) for d in pilot_to_fca_displacements(col, lon, lat, geometry)]
        _within_stroke("--col/--lon/--lat: the FCA displacements", displacements, stroke_m)
    for name, value in (("col", col), ("lon", lon), ("lat", lat)):
        if not math.isfinite(value):
            raise BadInput(f"--{name}: must be finite, got {value}")
    attitude = swashplate_attitude(displacements, geometry)
    data = {
        "pilot": {"col_m": float(col), "lon_m": float(lon), "lat_m": float(lat)},
        "fca_displacements_m": {
            "forward": displacements[0],
            "left": displacements[1],
            "right": displacements[2],
        },
        "pitch_alpha_deg": float(attitude.pitch_deg),
        "roll_beta_deg": float(attitude.roll_deg),
        "heave_lambda_m": float(attitude.heave_m),
        "side_length_m": args.side,
    }
    if args.json:
        print_json(data)
        return 0
    print(
        table(
            ["quantity", "value"],
            [
                ("collective [m]", data["pilot"]["col_m"]),
                ("longitudinal cyclic [m]", data["pilot"]["lon_m"]),
                ("lateral cyclic [m]", data["pilot"]["lat_m"]),
                ("forward FCA D1 [m]", displacements[0]),
                ("left FCA D2 [m]", displacements[1]),
                ("right FCA D3 [m]", displacements[2]),
                ("pitch alpha [deg]", data["pitch_alpha_deg"]),
                ("roll beta [deg]", data["roll_beta_deg"]),
                ("heave lambda [m]", data["heave_lambda_m"]),
            ],
        )
    )
    return 0
