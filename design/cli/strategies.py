"""``swashlab strategies``: the thesis's table 4.1 on the physically derived model."""

from __future__ import annotations

import argparse
from pathlib import Path

from swashlab.design.cli.arguments import add_choice
from swashlab.design.cli.common import add_param_arguments, plant_overrides
from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import number, print_json, table
from swashlab.design.loop.controller import ControllerParameters
from swashlab.design.loop.strategies import strategies
from swashlab.models import thesis
from swashlab.models.reads import check_overrides

__all__ = ["DEFAULT_OUT", "plot_path", "register"]

DEFAULT_OUT = "results/strategies"
"""Where ``--plot`` writes without a file name: a results folder (git-ignored), as a study's
``results/<name>``, never the current folder itself."""


def plot_path(plot: str | None, out: str, kind: str) -> Path | None:
    """The Bode overlay's file: ``plot`` when it names one, else ``<out>/strategies-<kind>.png``;
    None without ``--plot``."""
    if plot is None:
        return None
    return Path(plot) if plot else Path(out) / f"strategies-{kind}.png"


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab strategies`` to the command parsers ``sub``."""
    parser = sub.add_parser("strategies", help="thesis table 4.1: f2/f1 strategies x P/PI SCA")
    parser.add_argument(
        "kind",
        nargs="?",
        choices=("2mass", "3mass"),
        default="3mass",
        help="plant model: 2mass or 3mass (piston, swashplate, blades; the default)",
    )
    add_param_arguments(parser)
    add_number(
        parser,
        "--servo-damping",
        "damping_ratio",
        "damping ratio of the eq. 4.3 servo (7 as printed, 0.7 intended)",
        default=7.0,
    )
    add_choice(
        parser,
        "--feedback-actuator",
        ("servo", "ideal"),
        "the actuator that feeds the SCA back: servo (eq. 4.3) or ideal",
    )
    parser.add_argument(
        "--plot",
        metavar="PNG",
        nargs="?",
        const="",
        help="write a Bode overlay: to PNG when given, else strategies-KIND.png in --out",
    )
    parser.add_argument(
        "--out",
        metavar="FOLDER",
        default=DEFAULT_OUT,
        help=f"folder of the Bode overlay when --plot names no file (default: {DEFAULT_OUT})",
    )
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    overrides = plant_overrides(args)
    check_overrides(args.kind, overrides)
    params = thesis(**overrides)
    controller = ControllerParameters.default(servo_damping_ratio=args.servo_damping)
    items = strategies(args.kind, params, controller, feedback_actuator=args.feedback_actuator)
    from swashlab.design.analysis.evaluation import evaluate_strategies  # SciPy: when used

    results = evaluate_strategies(items)
    rows = []
    records = []
    for s, e in results:
        record = {"strategy": s.name, "sca": s.sca, "f2_f1": s.f2_f1, **e.to_dict()}
        records.append(record)
        if not e.stable:
            rows.append((s.name, s.sca, s.f2_f1, "UNSTABLE", "", "", "", "", "", "", "", ""))
            continue
        xp, xr = e.channels["x_p"], e.channels["x_R"]
        usage = e.sine_usage
        rows.append(
            (
                s.name,
                s.sca,
                s.f2_f1,
                f"{xp.bandwidth_hz:.2f}/{xp.upper_bandwidth_hz:.2f}",
                f"{xp.peak_db:+.1f}@{xp.peak_hz:.3g}",
                f"{xr.bandwidth_hz:.2f}/{xr.upper_bandwidth_hz:.2f}",
                f"{xr.peak_db:+.1f}@{xr.peak_hz:.3g}",
                f"{e.margins.phase_margin_deg:.1f}",
                f"{usage.peaks['x_v'] * 1e3:.3f}" if usage else "",
                f"{usage.peak_flow_l_per_min:.1f}" if usage else "",
                f"{usage.peaks['x_p'] * 1e3:.1f}" if usage else "",
                number(usage.peaks.get("x_fbact"), ".1f", 1e3) if usage else "",
            )
        )
    plot = plot_path(args.plot, args.out, args.kind)
    if plot is not None:
        plot.parent.mkdir(parents=True, exist_ok=True)
        from swashlab.design.report.bode import bode_overlay

        curves = [
            (f"{s.sca}, f2/f1={s.f2_f1:g}", s.design.state_space()) for s, e in results if e.stable
        ]
        bode_overlay(
            curves,
            ["x_p", "x_R"],
            str(plot),
            title=f"thesis strategies, {args.kind}, servo zeta = {args.servo_damping:g}",
        )
    if args.json:
        print_json(
            {
                "model": args.kind,
                "servo_damping_ratio": args.servo_damping,
                "strategies": records,
                "plot": None if plot is None else str(plot),
            }
        )
        return 0
    print(
        f"thesis table 4.1 on the {args.kind} model (servo zeta {args.servo_damping:g}, "
        f"{args.feedback_actuator} feedback actuator); bandwidths first/last -3 dB [Hz], "
        "peaks dB re DC @ Hz; usage for a 1 cm pilot sine at the x_R bandwidth"
    )
    print(
        table(
            [
                "strategy",
                "SCA",
                "f2/f1",
                "x_p bw",
                "x_p peak",
                "x_R bw",
                "x_R peak",
                "PM [deg]",
                "spool [mm]",
                "flow [L/min]",
                "piston [mm]",
                "fb act [mm]",
            ],
            rows,
        )
    )
    if plot is not None:
        print(f"\nBode plot: {plot}")
    return 0
