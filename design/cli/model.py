"""``swashlab model show|ss|simulate``: the plant's datasheet, modes and state space."""

from __future__ import annotations

import argparse
import time

import numpy as np

from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import SIGNAL_FIELDS, print_json, state_space_data, table
from swashlab.models import KINDS, linear_model, nonlinear_model, parameter_info, thesis
from swashlab.models.bench import BENCH_SINE_TESTS, run_bench_test
from swashlab.models.parameter_files import file_overrides
from swashlab.models.parameters import PlantParameters, parse_assignments
from swashlab.models.reads import check_overrides
from swashlab.models.units import M3_PER_S_TO_L_PER_MIN

__all__ = ["modes", "register"]

_KIND = (
    "plant model: 1mass (piston and load as one mass), 2mass (piston and a rotor mass) or "
    "3mass (piston, swashplate and blades)"
)
_LOOP = (
    "closed: the mechanical feedback lever closes the loop, pilot input x_i; open: the spool "
    "opening x_v is the input (default closed)"
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab model`` to the command parsers ``sub``."""
    parser = sub.add_parser("model", help="inspect the plant models")
    commands = parser.add_subparsers(
        dest="model_command",
        required=True,
        help="what to show; `swashlab model COMMAND --help` for its arguments",
    )

    show = commands.add_parser("show", help="parameters, modes, DC gain, poles, stability")
    _common(show)
    show.add_argument("--loop", choices=("closed", "open"), default="closed", help=_LOOP)
    show.set_defaults(run=_show)

    ss = commands.add_parser("ss", help="A, B, C, D with signal names and units")
    _common(ss)
    ss.add_argument("--loop", choices=("closed", "open"), default="closed", help=_LOOP)
    ss.set_defaults(run=_ss)

    sim = commands.add_parser("simulate", help="a thesis bench sine test on the nonlinear model")
    sim.add_argument("test", choices=tuple(BENCH_SINE_TESTS), help="thesis 3.1.4.2 test name")
    sim.add_argument("--kind", choices=KINDS, default="3mass", help=_KIND + " (default 3mass)")
    add_number(sim, "--duration", "duration_s", "simulated time [s] (at most 600)", default=30.0)
    _params(sim)
    sim.set_defaults(run=_simulate)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", choices=KINDS, help=_KIND)
    _params(parser)


def _params(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="override a parameter"
    )
    parser.add_argument(
        "--params", default=None, metavar="FILE", help="a parameter-set file; --param wins"
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def modes(poles: np.ndarray) -> list[dict[str, float]]:
    """Natural frequency [Hz] and damping ratio of each real pole and conjugate pair."""
    out = []
    for pole in sorted(poles, key=lambda z: (abs(z), -z.imag)):
        if pole.imag < 0:
            continue
        w = abs(pole)
        out.append(
            {
                "natural_frequency_hz": w / (2 * np.pi),
                "damping_ratio": -pole.real / w if w > 0 else float("nan"),
                "oscillatory": bool(pole.imag > 0),
            }
        )
    return out


def _overridden(args: argparse.Namespace) -> PlantParameters:
    """The datasheet (``--params FILE`` or the default) with ``--param`` on top; an override the
    model kind ignores is refused."""
    overrides = parse_assignments(args.param)
    check_overrides(args.kind, overrides)
    base = file_overrides(args.params, kind=args.kind) if args.params else {}
    return thesis(**{**base, **overrides})


def _show(args: argparse.Namespace) -> int:
    params = _overridden(args)
    ss = linear_model(args.kind, args.loop).numeric(params)
    poles = ss.poles()
    stable = bool(np.all(poles.real < 0))
    input_name = ss.inputs[0].name
    dc = {}
    if not np.any(np.isclose(poles, 0.0, atol=1e-9)):
        gains = ss.dc_gain()[:, 0]
        dc = {f"{o.name}/{input_name}": float(g) for o, g in zip(ss.outputs, gains, strict=True)}
    info = {i.name: i for i in parameter_info()}
    data = {
        "model": f"{args.kind} ({args.loop} loop, linear)",
        "parameters": [
            {
                "name": k,
                "value": v,
                "unit": info[k].unit,
                "meaning": info[k].meaning,
                "source": info[k].source,
            }
            for k, v in params.as_dict().items()
        ],
        "modes": modes(poles),
        "dc_gain": dc,
        "poles": [{"re": float(p.real), "im": float(p.imag)} for p in poles],
        "stable": stable,
    }
    if args.json:
        print_json(data)
        return 0
    print(f"model {data['model']}\n")
    print(
        table(
            ["parameter", "value", "unit", "source"],
            [(r["name"], r["value"], r["unit"], r["source"]) for r in data["parameters"]],
        )
    )
    print()
    print(
        table(
            ["mode", "f_n [Hz]", "damping ratio"],
            [
                (
                    i + 1,
                    m["natural_frequency_hz"],
                    m["damping_ratio"] if m["oscillatory"] else "real pole",
                )
                for i, m in enumerate(data["modes"])
            ],
        )
    )
    print()
    if dc:
        print(table(["DC gain", "value"], [(k, v) for k, v in dc.items()]))
    else:
        print("DC gain: infinite (the open loop integrates)")
    print(f"\nstable: {'yes' if stable else 'NO'}")
    return 0


def _ss(args: argparse.Namespace) -> int:
    params = _overridden(args)
    ss = linear_model(args.kind, args.loop).numeric(params)

    data = {
        "model": f"{args.kind} ({args.loop} loop, linear)",
        "note": "x_si = scale * x: states are scaled; inputs and outputs are SI",
        **state_space_data(ss, SIGNAL_FIELDS, SIGNAL_FIELDS),
    }
    if args.json:
        print_json(data)
        return 0
    np.set_printoptions(linewidth=140, precision=5)
    print(f"model {data['model']}; {data['note']}")
    for key in ("states", "inputs", "outputs"):
        print(f"{key}: " + ", ".join(f"{s['name']} [{s['unit']}]" for s in data[key]))
    for key in "ABCD":
        print(f"{key} =\n{data[key]}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    params = _overridden(args)
    test = BENCH_SINE_TESTS[args.test]
    system = nonlinear_model(args.kind)
    started = time.perf_counter()
    sim, fit = run_bench_test(system, params, test, duration_s=args.duration)
    elapsed = time.perf_counter() - started
    gain = params.lever_b / params.lever_a
    data = {
        "test": test.name,
        "source": test.source,
        "model": f"{args.kind} nonlinear",
        "frequency_hz": test.frequency_hz,
        "simulated_amplitude_db": 20 * np.log10(fit.amplitude_ratio / gain),
        "measured_amplitude_db": test.measured_amplitude_db,
        "simulated_phase_lag_deg": fit.phase_lag_deg,
        "measured_phase_lag_deg": test.measured_phase_lag_deg,
        "P_A_range_pa": [float(sim["P_A"].min()), float(sim["P_A"].max())],
        "P_B_range_pa": [float(sim["P_B"].min()), float(sim["P_B"].max())],
        "peak_supply_flow_l_per_min": float(sim["Q_S"].max() * M3_PER_S_TO_L_PER_MIN),
        "peak_spool_opening_m": float(np.abs(sim["x_v"]).max()),
        "simulated_time_s": args.duration,
        "wall_time_s": elapsed,
    }
    if args.json:
        print_json(data)
        return 0
    print(
        f"{test.name} ({test.source}): {test.frequency_hz} Hz, ±{test.pilot_amplitude_m * 100:g}"
        f" cm pilot, {-test.static_load_n / 1e3:g} kN ± {-test.dynamic_load_n / 1e3:g} kN load,"
        f" {args.kind} nonlinear model"
    )
    print(
        table(
            ["", "simulated", "bench"],
            [
                (
                    "amplitude [dB re b/a]",
                    data["simulated_amplitude_db"],
                    test.measured_amplitude_db,
                ),
                ("phase lag [deg]", data["simulated_phase_lag_deg"], test.measured_phase_lag_deg),
            ],
        )
    )
    pa = [v / 1e6 for v in data["P_A_range_pa"]]
    pb = [v / 1e6 for v in data["P_B_range_pa"]]
    print(
        f"chamber pressures: P_A {pa[0]:.2f}..{pa[1]:.2f} MPa, P_B {pb[0]:.2f}..{pb[1]:.2f} MPa"
        f" (tank {params.tank_pressure / 1e6:g}, supply {params.supply_pressure / 1e6:g} MPa)"
    )
    print(
        f"peak supply flow {data['peak_supply_flow_l_per_min']:.2f} L/min "
        f"(pump share {params.pump_flow_per_fca * M3_PER_S_TO_L_PER_MIN:.2f} L/min per FCA); "
        f"{args.duration:g} s simulated in {elapsed * 1e3:.0f} ms"
    )
    return 0
