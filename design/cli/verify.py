"""``swashlab verify STUDY|RESULT|--design …``: a design on the nonlinear rig."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from swashlab.design.cli.arguments import add_no_progress, add_parameter_set
from swashlab.design.cli.common import (
    add_design_arguments,
    infer_structure,
    parse_design,
    plant_overrides,
    study_variables,
)
from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import print_json, table
from swashlab.design.limits import stroke_range
from swashlab.design.loop.controller import ControllerParameters
from swashlab.design.loop.design import Design
from swashlab.models import KINDS
from swashlab.models.errors import BadInput
from swashlab.models.parameters import thesis

if TYPE_CHECKING:  # the rig and its sources load SciPy and more: imported when used
    from swashlab.design.verify import Verification

__all__ = ["format_verification", "register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab verify`` to the command parsers ``sub``."""
    parser = sub.add_parser(
        "verify", help="check a design on the nonlinear rig (three FCAs, one pump)"
    )
    parser.add_argument(
        "source", nargs="?", help="study file (.toml), its results folder or a result.json"
    )
    parser.add_argument("--kind", choices=KINDS, default="3mass", help="model for --design")
    add_design_arguments(parser)
    add_parameter_set(parser)
    add_number(
        parser,
        "--amplitude",
        stroke_range(thesis().piston_half_stroke, amplitude=True),
        "pilot amplitude [m], within the stroke (default 0.01)",
        default=0.01,
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    add_no_progress(parser, "each sine and check: its time and result")
    parser.set_defaults(run=_verify)


def _design(args: argparse.Namespace) -> tuple[Design, str]:
    if args.source and args.design:
        raise BadInput("verify: give a study/result or --design, not both")
    if args.source:
        from swashlab.design.verify.sources import best_design, result_of

        record, label = result_of(args.source)
        design = best_design(record, label)
        if args.param or args.params:
            design = Design(
                design.kind,
                design.params.replace(
                    **plant_overrides(args, design.kind, study_variables(record))
                ),
                design.structure,
                design.controller,
            )
        return design, f"best design of {label}"
    if not args.design:
        raise BadInput("verify: give a study file, a result or --design")
    plant, controller = parse_design(args.design)
    params = thesis(**{**plant_overrides(args), **plant})
    values = ControllerParameters.default().replace(**controller)
    return Design(args.kind, params, infer_structure(args, controller), values), "--design"


def format_verification(v: Verification) -> list[str]:
    """The verification as text lines: the response table, then one verdict per check."""
    lines = []
    rows = [
        [
            f"{r.amplitude_m * 1e3:g}",
            "failed: " + r.reason if r.reason else f"{r.bandwidth_hz:.3f}",
            "" if r.reason else f"{r.bandwidth_hz / v.linear_bandwidth_hz - 1:+.1%}",
            "" if r.reason else f"{r.peak_db:+.2f}",
            "" if r.reason else f"{r.linear_peak_db:+.2f}",
        ]
        for r in v.responses
    ]
    if rows:
        rows.append(["linear", f"{v.linear_bandwidth_hz:.3f}", "", f"{v.linear_peak_db:+.2f}", ""])
        heads = [
            "pilot amplitude [mm]",
            "−3 dB bandwidth [Hz]",
            "vs linear",
            "largest gain [dB]",
            "linear there [dB]",
        ]
        lines.append(table(heads, rows))
        lines.append("(largest gain: over the sampled frequencies; linear row: resonant peak)")
        lines.append("")
    for check in v.checks:
        mark = "PASS" if check.passed else ("FAIL" if check.ok else "FAILED RUN")
        lines.append(f"{check.name:10s} {mark:10s} {check.verdict}")
    return lines


def _verify(args: argparse.Namespace) -> int:
    design, label = _design(args)
    stroke_range(design.params.piston_half_stroke, amplitude=True).check(
        "--amplitude", args.amplitude
    )
    from swashlab.design.progress import SILENT, Lines

    progress = SILENT if args.no_progress else Lines(sys.stderr)
    progress.note(f"verify the {label} ({design.kind}): loading the rig")
    from swashlab.design.verify import verify_design

    v = verify_design(design, amplitude_m=args.amplitude, progress=progress)
    if args.json:
        print_json({"design": label, **v.to_dict()})
        return 0
    print(f"Nonlinear verification of the {label} ({design.kind}, {design.structure.key})")
    print(f"rig: three FCAs at 120°, one pump of {design.params.pump_flow * 6e4:.1f} L/min")
    print()
    for line in format_verification(v):
        print(line)
    print(f"({v.seconds:.1f} s)")
    return 0
