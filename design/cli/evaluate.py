"""``swashlab evaluate``: every metric of one design, both outputs."""

from __future__ import annotations

import argparse
import math

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.cli.common import (
    add_design_arguments,
    add_param_arguments,
    infer_structure,
    parse_design,
    plant_overrides,
)
from swashlab.design.cli.output import print_json, table
from swashlab.design.loop.controller import ControllerParameters
from swashlab.models import thesis


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "evaluate",
        help="all metrics of one design",
        description="All metrics of one design (KIND with --design), or every row of a gain "
        "table re-evaluated (--table, as `swashlab import`), or its design interpolated --at a "
        "scheduling value and checked for stability and the table's constraints.",
    )
    parser.add_argument("kind", nargs="?", choices=("2mass", "3mass"))
    add_param_arguments(parser)
    add_design_arguments(parser)
    parser.add_argument("--ss", action="store_true", help="add the closed-loop A, B, C, D (JSON)")
    parser.add_argument(
        "--table", metavar="FILE", help="re-evaluate a gain table (.csv, .json, .mat or folder)"
    )
    parser.add_argument(
        "--at",
        type=float,
        default=None,
        metavar="VALUE",
        help="with --table: the design linearly interpolated at this scheduling value",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    if args.table is not None:
        flags = {
            "kind": "KIND",
            "design": "--design",
            "param": "--param",
            "sca": "--sca",
            "feedback_actuator": "--feedback-actuator",
            "servo_damping": "--servo-damping",
            "ss": "--ss",
        }
        given = [
            flag
            for name, flag in flags.items()
            if getattr(args, name, None) not in (None, "", [], False)
        ]
        if given:
            raise ValueError(f"--table: the table fixes the design; drop {given[0]}")
        from swashlab.design.cli.gaintable import import_table

        return import_table(argparse.Namespace(table=args.table, at=args.at, json=args.json))
    if args.kind is None:
        raise ValueError("evaluate: give KIND (2mass or 3mass), or --table FILE")
    if args.at is not None:
        raise ValueError("--at: only with --table")
    plant_design, controller_values = parse_design(args.design)
    params = thesis(**{**plant_overrides(args), **plant_design})
    if args.servo_damping is not None:
        controller_values["servo_damping_ratio"] = args.servo_damping
    controller = ControllerParameters.default(**controller_values)
    structure = infer_structure(args, controller_values)
    design = Design(args.kind, params, structure, controller)
    result = evaluate(design)
    data = {
        "model": args.kind,
        "structure": structure.key,
        "design": {"layshaft_ratio": params.layshaft_ratio, **controller.as_dict()},
        **result.to_dict(),
    }
    if args.ss:
        ss = design.state_space()
        data["state_space"] = {
            "states": [{"name": s.name, "unit": s.unit, "scale": s.scale} for s in ss.states],
            "inputs": [{"name": s.name, "unit": s.unit} for s in ss.inputs],
            "outputs": [{"name": s.name, "unit": s.unit} for s in ss.outputs],
            "A": ss.A,
            "B": ss.B,
            "C": ss.C,
            "D": ss.D,
        }
    if args.json:
        print_json(data)
        return 0
    print(f"{args.kind}, {structure.key}, K_ls = {params.layshaft_ratio:.6g}")
    if not result.stable:
        print(
            f"stable: NO (largest real part of a pole {result.max_real_pole:.4g} 1/s); "
            "no bandwidth or peak for an unstable design"
        )
        return 0
    rows = []
    for label, key, fmt in (
        ("DC gain", "dc_gain", "{:.6g}"),
        ("-3 dB bandwidth [Hz] (first drop)", "bandwidth_hz", "{:.4g}"),
        ("-3 dB range [Hz] (last crossing)", "upper_bandwidth_hz", "{:.4g}"),
        ("resonant peak [dB re DC]", "peak_db", "{:.3f}"),
        ("peak frequency [Hz]", "peak_hz", "{:.4g}"),
        ("phase at 10 Hz [deg]", "phase_deg", "{:.2f}"),
        ("rise time 10-90 % [s]", "rise_time_s", "{:.4g}"),
        ("settling time 2 % [s]", "settling_time_s", "{:.4g}"),
        ("overshoot [%]", "overshoot_pct", "{:.3g}"),
    ):
        rows.append((label, *[fmt.format(getattr(c, key)) for c in result.channels.values()]))
    print(table(["metric", *(f"x_i -> {k}" for k in result.channels)], rows))
    m = result.margins
    print(
        f"\nloop broken at the valve: gain margin {m.gain_margin_db:.2f} dB at "
        f"{m.phase_crossover_hz:.4g} Hz, phase margin {m.phase_margin_deg:.2f} deg at "
        f"{m.gain_crossover_hz:.4g} Hz"
    )
    usage_rows = []
    for usage in (result.sine_usage, result.step_usage):
        if usage is None:
            continue
        label = (
            f"sine {usage.amplitude_m * 100:g} cm @ {usage.frequency_hz:.3g} Hz"
            if usage.test == "sine"
            else f"step {usage.amplitude_m * 100:g} cm"
        )
        p = usage.peaks
        usage_rows.append(
            (
                label,
                p.get("x_v", math.nan) * 1e3,
                usage.peak_flow_l_per_min,
                p.get("x_p", math.nan) * 1e3,
                p.get("x_SCA", math.nan) * 1e3,
                p.get("x_fbact", math.nan) * 1e3,
            )
        )
    print()
    print(
        table(
            [
                "pilot input",
                "spool [mm]",
                "flow [L/min]",
                "piston [mm]",
                "SCA [mm]",
                "fb act. [mm]",
            ],
            usage_rows,
        )
    )
    print(
        f"limits: spool {params.valve_max_opening * 1e3:g} mm, pump share "
        f"{params.pump_flow_per_fca * 6e4:.2f} L/min, stroke ±{params.piston_half_stroke * 1e3:g}"
        " mm"
    )
    return 0
