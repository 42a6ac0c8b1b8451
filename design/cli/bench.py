"""``swashlab bench replay [TEST…]``: the thesis's bench tests on the nonlinear rig."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from swashlab.design.cli.common import add_param_arguments, plant_overrides
from swashlab.design.cli.output import print_json, table
from swashlab.design.verify.bench import ALL_TESTS, replay, sine_row, step_row
from swashlab.models import KINDS
from swashlab.models.errors import BadInput
from swashlab.models.parameters import parse_assignments, thesis
from swashlab.models.reads import check_overrides
from swashlab.models.replay import Rig, SineReplay
from swashlab.models.rig import FCA_NAMES

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab bench`` to the command parsers ``sub``."""
    parser = sub.add_parser("bench", help="replay the thesis's bench tests on the nonlinear rig")
    commands = parser.add_subparsers(
        dest="bench_command",
        required=True,
        help="what to run; `swashlab bench COMMAND --help` for its arguments",
    )
    rep = commands.add_parser(
        "replay", help="step tests (table 3.7) and sine tests (table 3.8) beside the bench"
    )
    rep.add_argument("tests", nargs="*", metavar="TEST", help=f"default all: {' '.join(ALL_TESTS)}")
    rep.add_argument(
        "--kind", choices=KINDS, default="1mass", help="FCA model (default 1mass: no rotor)"
    )
    add_param_arguments(rep)
    rep.add_argument("--plot", metavar="DIR", help="write one figure per test into DIR")
    rep.set_defaults(run=_replay)


def _f(value: float, digits: int = 3) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pressures(row: dict) -> str:
    """The lowest supply / chamber pressures [MPa] column, flagged when a chamber cavitated."""
    cavitation = " CAVITATION" if row.get("cavitation") else ""
    return (
        f"{_f(row['min_supply_pressure_mpa'], 2)} / "
        f"{_f(row['min_chamber_pressure_mpa'], 2)}{cavitation}"
    )


def _replay(args: argparse.Namespace) -> int:
    check_overrides(args.kind, parse_assignments(args.param))
    params = thesis(**plant_overrides(args))
    unknown = [n for n in args.tests if n not in ALL_TESTS]
    if unknown:
        raise BadInput(f"test {unknown[0]}: unknown; expected one of {', '.join(ALL_TESTS)}")
    started = time.perf_counter()
    rig = Rig(params, kind=args.kind)
    results = replay(rig, args.tests)
    seconds = time.perf_counter() - started
    sines = [sine_row(r) for r in results if isinstance(r, SineReplay)]
    steps = [step_row(r) for r in results if not isinstance(r, SineReplay)]
    figures = []
    if args.plot:
        from swashlab.design.verify.plots import plot_run

        ratio = params.lever_b / params.lever_a
        for r in results:
            if r.ok and r.run is not None:
                name = r.test.name if isinstance(r, SineReplay) else r.name
                fcas = ("F",) if isinstance(r, SineReplay) else FCA_NAMES
                path = Path(args.plot) / f"{name}.png"
                figures.append(
                    str(plot_run(r.run, f"{name} (model, {args.kind})", path, fcas, ratio))
                )
    if args.json:
        print_json({"kind": args.kind, "steps": steps, "sines": sines, "figures": figures})
        return 0
    print(f"Bench tests on the nonlinear rig ({args.kind} FCAs, table 3.5 pump), thesis 3.1.4")
    if steps:
        rows = []
        for s in steps:
            if not s["ok"]:
                rows.append([s["test"], f"failed: {s['reason']}"] + [""] * 9)
                continue
            ref = s["thesis_angle"]
            angle = "" if ref is None else f"{ref['axis']} {ref['deg']:+.2f}"
            rows.append(
                [
                    s["test"],
                    " ".join(f"{v:+.2f}" for v in s["final_mm"].values()),
                    _f(s["rise_time_s"]),
                    _f(s["overshoot_pct"], 2),
                    _f(s["settling_time_s"]),
                    f"{s['pitch_deg']:+.3f} / {s['roll_deg']:+.3f}",
                    angle,
                    _f(s["angle_error_pct"], 2),
                    _f(s["peak_spool_opening_mm"]),
                    _f(s["peak_flow_demand_l_per_min"], 1),
                    _pressures(s),
                ]
            )
        print("\nStep tests (table 3.7, eq. 3.1 input, 5 kN ± 1 kN load)")
        print(
            table(
                [
                    "test",
                    "x_p F L R [mm]",
                    "rise [s]",
                    "overshoot [%]",
                    "settling [s]",
                    "α / β [°]",
                    "thesis [°]",
                    "error [%]",
                    "spool [mm]",
                    "flow [L/min]",
                    "min P_S / chamber [MPa]",
                ],
                rows,
            )
        )
    if sines:
        rows = []
        for s in sines:
            if not s["ok"]:
                rows.append([s["test"], _f(s["frequency_hz"]), f"failed: {s['reason']}"] + [""] * 7)
                continue
            rows.append(
                [
                    s["test"],
                    _f(s["frequency_hz"]),
                    _f(s["model_amplitude_db"], 2),
                    _f(s["bench_amplitude_db"], 2),
                    f"{s['amplitude_error_db']:+.2f}",
                    _f(s["model_phase_lag_deg"], 2),
                    _f(s["bench_phase_lag_deg"], 2),
                    f"{s['phase_error_deg']:+.2f}",
                    _f(s["peak_flow_demand_l_per_min"], 1),
                    _pressures(s),
                ]
            )
        print("\nSine tests (table 3.8, ±1 cm on the Forward FCA, 5 kN ± 1 kN load)")
        print(
            table(
                [
                    "test",
                    "f [Hz]",
                    "model [dB]",
                    "bench [dB]",
                    "error [dB]",
                    "model lag [°]",
                    "bench lag [°]",
                    "error [°]",
                    "flow [L/min]",
                    "min P_S / chamber [MPa]",
                ],
                rows,
            )
        )
        print(
            "amplitude re b/a and lag behind −x_i: the fundamental over the last whole cycles of "
            "the second half of each run"
        )
    for path in figures:
        print(f"figure: {path}")
    print(f"({len(results)} test{'s' * (len(results) != 1)} in {seconds:.1f} s)")
    return 0
