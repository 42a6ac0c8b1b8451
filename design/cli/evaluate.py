"""``swashlab evaluate``: every metric of one design, both outputs."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from swashlab.design.cli.common import add_at_argument, add_design_options, args_design
from swashlab.design.cli.output import print_json, state_space_data, table
from swashlab.models.errors import BadInput
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

if TYPE_CHECKING:  # the evaluation loads SciPy: imported when a design is evaluated
    from swashlab.design.analysis.evaluation import Usage

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab evaluate`` to the command parsers ``sub``: one design from KIND and its
    options, or a gain table's rows (``--table``, optionally interpolated ``--at`` a value)."""
    parser = sub.add_parser(
        "evaluate",
        help="all metrics of one design",
        description="All metrics of one design (KIND with --design), or every row of a gain "
        "table re-evaluated (--table, as `swashlab import`), or its design interpolated --at a "
        "scheduling value and checked for stability and the table's constraints.",
    )
    parser.add_argument(
        "kind",
        nargs="?",
        choices=("2mass", "3mass"),
        help="plant model: 2mass (piston and a rotor mass) or 3mass (piston, swashplate, blades)",
    )
    add_design_options(parser)
    parser.add_argument("--ss", action="store_true", help="add the closed-loop A, B, C, D (JSON)")
    parser.add_argument(
        "--table", metavar="FILE", help="re-evaluate a gain table (.csv, .json, .mat or folder)"
    )
    add_at_argument(
        parser, "with --table: the design linearly interpolated at this scheduling value"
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
            raise BadInput(f"--table: the table fixes the design; drop {given[0]}")
        from swashlab.design.cli.gaintable import import_table

        return import_table(argparse.Namespace(table=args.table, at=args.at, json=args.json))
    if args.kind is None:
        raise BadInput("evaluate: give KIND (2mass or 3mass), or --table FILE")
    if args.at is not None:
        raise BadInput("--at: only with --table")
    design = args_design(args)
    params, structure, controller = design.params, design.structure, design.controller
    from swashlab.design.analysis.evaluation import evaluate
    from swashlab.design.analysis.usage_limits import over_limits, usage_checks

    result = evaluate(design)
    data = {
        "model": args.kind,
        "structure": structure.key,
        "design": {"layshaft_ratio": params.layshaft_ratio, **controller.as_dict()},
        **result.to_dict(),
    }
    labels = {}
    for key, usage in (("sine_usage", result.sine_usage), ("step_usage", result.step_usage)):
        if usage is not None and data.get(key) is not None:
            data[key]["limits"] = usage_checks(usage, params)
            labels[_usage_label(usage)] = usage
    over = over_limits(labels, params)
    data["within_limits"] = not over
    if args.ss:
        data["state_space"] = state_space_data(design.state_space(), ("name", "unit", "scale"))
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
        label = _usage_label(usage)
        p = usage.peaks
        checks = usage_checks(usage, params)
        usage_rows.append(
            (
                label,
                _marked(p.get("x_v", math.nan) * 1e3, checks.get("x_v")),
                _marked(usage.peak_flow_l_per_min, checks.get("Q_L")),
                _marked(p.get("x_p", math.nan) * 1e3, checks.get("x_p")),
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
        f"{params.pump_flow_per_fca * M3_PER_S_TO_L_PER_MIN:.2f} L/min, "
        f"stroke ±{params.piston_half_stroke * 1e3:g} mm"
    )
    print(
        "within limits: yes"
        if not over
        else f"within limits: NO ({'; '.join(over)} over its limit)"
    )
    return 0


def _usage_label(usage: Usage) -> str:
    """``sine 1 cm @ 4.1 Hz`` or ``step 1 cm``: the pilot input of a usage row."""
    if usage.test == "sine":
        return f"sine {usage.amplitude_m * 100:g} cm @ {usage.frequency_hz:.3g} Hz"
    return f"step {usage.amplitude_m * 100:g} cm"


def _marked(value: float, check: dict | None) -> float | str:
    """A usage figure as the table prints it, with ``(over)`` when above its limit."""
    if check is None or check["within_limit"]:
        return value
    return f"{value:.6g} (over)"
