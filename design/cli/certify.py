"""``swashlab certify``: a quadratic-stability certificate over a box of plant parameters."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from swashlab.design.cli.arguments import add_choice
from swashlab.design.cli.common import (
    add_design_options,
    args_design,
    design_values,
    study_variables,
)
from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import print_json, table
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.loop.design import Design
from swashlab.models import PlantParameters
from swashlab.models.errors import BadInput

if TYPE_CHECKING:  # the certificate loads SciPy and cvxpy: imported when certifying
    from swashlab.design.robustness.certificate import Certificate

__all__ = ["register", "study_design"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab certify`` to the command parsers ``sub``."""
    parser = sub.add_parser(
        "certify",
        help="common quadratic Lyapunov function over a parameter box (SDP), checked by sampling",
    )
    parser.add_argument(
        "kind",
        choices=("2mass", "3mass"),
        help="plant model: 2mass (piston and a rotor mass) or 3mass (piston, swashplate, blades)",
    )
    add_design_options(parser)
    parser.add_argument(
        "--study",
        metavar="RESULT_OR_STUDY_FILE",
        help="certify a study's best design: its result.json, results folder or study file",
    )
    parser.add_argument(
        "--range",
        action="append",
        required=True,
        metavar="NAME=LO:HI|±PCT%",
        help="an uncertain parameter and its interval (absolute, or ± per cent of the design's "
        "value); repeat for each parameter",
    )
    add_number(
        parser,
        "--samples",
        "samples",
        "Sobol samples of the box for the sampling check (0: none; default 4096)",
        default=4096,
        integer=True,
    )
    add_number(parser, "--seed", "seed", "Sobol scrambling seed", default=0, integer=True)
    add_choice(
        parser,
        "--vertices",
        ("corners", "theta-box"),
        "vertex set: the box's corners (exact hull) or the θ box (conservative)",
    )
    add_choice(
        parser, "--solver", ("CLARABEL", "SCS"), "the cvxpy SDP solver (SCS: first-order, looser)"
    )
    add_number(
        parser,
        "--decay-steps",
        "decay_steps",
        "bisection steps raising the proven decay rate (0: first certificate only)",
        default=6,
        integer=True,
    )
    parser.set_defaults(run=_run)


def _load_record(target: str) -> dict:
    from swashlab.design.study.run import load_result
    from swashlab.design.study.schema import load_study

    path = Path(target)
    if path.is_dir():
        return load_result(path)
    if path.suffix == ".json":
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise BadInput(f"--study {target}: cannot read ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise BadInput(f"--study {target}: not JSON ({exc.msg}, line {exc.lineno})") from None
    return load_result(load_study(path).results_dir)


def study_design(target: str) -> Design:
    """The best design of a study record (also records written before ``best.design``)."""
    from swashlab.design.study.run import design_from_dict

    record = _load_record(target)
    best = record.get("best") if isinstance(record, dict) else None
    if not best:
        raise BadInput(f"--study {target}: the record has no best design")
    try:
        if "design" in best:
            return design_from_dict(best["design"])
        values = best.get("variables", {})
        plant = {k: v for k, v in values.items() if k in PlantParameters.names()}
        control = {k: v for k, v in values.items() if k in ControllerParameters.names()}
        return Design(
            record["model"],
            PlantParameters(**{**record["parameters"], **plant}),
            ControllerStructure(**record["study"]["structure"]),
            ControllerParameters(**{**record["controller"], **control}),
        )
    except (KeyError, TypeError) as exc:
        raise BadInput(f"--study {target}: not a study record ({exc})") from None


def _design(args: argparse.Namespace) -> Design:
    if args.study is None:
        return args_design(args)
    plant_values, controller_values = design_values(args, study_variables(_load_record(args.study)))
    for flag, value in (("--sca", args.sca), ("--feedback-actuator", args.feedback_actuator)):
        if value is not None:
            raise BadInput(f"{flag}: not with --study (the study fixes the structure)")
    base = study_design(args.study)
    if base.kind != args.kind:
        raise BadInput(f"--study {args.study}: its design is {base.kind}, not {args.kind}")
    return Design(
        base.kind,
        base.params.replace(**plant_values),
        base.structure,
        base.controller.replace(**controller_values),
    )


def _run(args: argparse.Namespace) -> int:
    from swashlab.design.robustness.certificate import certify, parse_range

    design = _design(args)
    ranges: dict[str, tuple[float, float]] = {}
    for text in args.range:
        name, bounds = parse_range(text, design)
        if name in ranges:
            raise BadInput(f"range {text}: {name} is given twice")
        ranges[name] = bounds
    cert = certify(
        design,
        ranges,
        solver=args.solver,
        vertices=args.vertices,
        samples=args.samples,
        seed=args.seed,
        decay_steps=args.decay_steps,
    )
    if args.json:
        print_json(
            {
                "model": design.kind,
                "structure": design.structure.key,
                "design": {
                    "layshaft_ratio": design.params.layshaft_ratio,
                    **design.controller.as_dict(),
                },
                **cert.to_dict(with_p=True),
            }
        )
        return 0
    _print(design, cert)
    return 0


def _print(design: Design, cert: Certificate) -> None:
    print(f"{design.kind}, {design.structure.key}, K_ls = {design.params.layshaft_ratio:.6g}")
    rows = []
    for name, (low, high) in cert.ranges.items():
        nominal = getattr(design.params, name, None)
        if nominal is None:
            nominal = getattr(design.controller, name)
        rows.append((name, low, nominal, high))
    print(table(["uncertain parameter", "low", "design", "high"], rows))
    print(f"\nθ (A is affine in these): {', '.join(cert.theta_names) or '-'}")
    verdict = "CERTIFIED" if cert.certified else "NOT CERTIFIED"
    print(f"\n{verdict}: {cert.message}")
    seconds = "" if cert.solve_seconds is None else f" in {cert.solve_seconds:.2f} s"
    print(f"solver: {cert.solver or '-'}, status {cert.solver_status}{seconds}")
    vertex_poles = ""
    if cert.vertex_max_real_part is not None:
        vertex_poles = f", largest real part of a pole {cert.vertex_max_real_part:.4g} 1/s"
    print(f"vertices: {cert.n_vertices} ({cert.vertices}){vertex_poles}")
    if cert.margin is not None:
        print(
            f"margin: every state decays at least as exp(-{cert.margin:.4g} t) "
            f"(cond P = {cert.condition_number:.3g})"
        )
    print(f"nominal: largest real part of a pole {cert.nominal_max_real_part:.4g} 1/s")
    if cert.n_samples:
        worst = ", ".join(f"{k}={v:.6g}" for k, v in (cert.worst_point or {}).items())
        print(
            f"sampling: {cert.n_samples} points (Sobol and corners), "
            f"{cert.sampled_unstable_fraction:.2%} unstable; largest real part "
            f"{cert.worst_real_part:.4g} 1/s at {worst}"
        )
