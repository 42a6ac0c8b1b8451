"""``swashlab table run``, ``swashlab export`` and ``swashlab import``: gain tables.

``table run FILE`` optimises a scheduled study at each operating point and writes
``<results>/gain-table.json``; ``export RESULT --format csv|json|mat`` writes a gain table (or a
study result's best design, as one row) for other tools; ``import TABLE`` (alias
``evaluate-table``) reads a table back, re-evaluates every row and checks that it reproduces the
stored metrics (exit 1 if not), or with ``--at VALUE`` evaluates the interpolated design.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

from swashlab.design.cli.arguments import add_parameter_set
from swashlab.design.cli.numbers import add_at_argument
from swashlab.design.cli.output import print_json, table
from swashlab.models.errors import BadInput, SwashlabError

__all__ = ["EXIT_NOT_REPRODUCED", "import_table", "register"]

EXIT_NOT_REPRODUCED = 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab table``, ``export`` and ``import`` to the command parsers ``sub``."""
    parser = sub.add_parser("table", help="gain tables: a study optimised per operating point")
    commands = parser.add_subparsers(
        dest="table_command",
        required=True,
        help="what to do with a gain table; `swashlab table COMMAND --help` for its arguments",
    )
    run = commands.add_parser("run", help="run a scheduled study file, write gain-table.json")
    run.add_argument("file", help="study file (TOML) with a [schedule] table")
    run.add_argument("--quick", action="store_true", help="quick_starts at the first point")
    run.add_argument("--json", action="store_true", help="the whole record as JSON")
    add_parameter_set(
        run,
        param=False,
        wins="the study's [model.parameters], design and scheduling variables win",
    )
    run.set_defaults(run=_run)

    export = sub.add_parser("export", help="write a gain table as CSV, JSON or MATLAB .mat")
    export.add_argument(
        "result", help="gain-table.json (or its folder), or a study's result.json (one row)"
    )
    export.add_argument(
        "--format",
        choices=("csv", "json", "mat"),
        help="output format (default: from --out's suffix)",
    )
    export.add_argument(
        "--out",
        help="output file (default: gain-table.<format> / best-design.<format> beside RESULT)",
    )
    export.set_defaults(run=_export)

    imp = sub.add_parser(
        "import",
        aliases=["evaluate-table"],
        help="re-evaluate a gain table (CSV, JSON or MAT), or its interpolated design --at",
    )
    imp.add_argument("table", help="gain table: .csv, .json, .mat, or a results folder")
    add_at_argument(imp, "evaluate the design linearly interpolated at this scheduling value")
    imp.add_argument("--json", action="store_true", help="machine-readable output")
    imp.set_defaults(run=import_table)


def _precheck(path: str, parameters: str | None) -> None:
    """The file read and its study tables validated before the table machinery (Optuna,
    CasADi) is imported, so that a bad file is refused in about a second (``load_schedule``
    checks it all again, the ``[schedule]`` table included)."""
    from swashlab.design.records import read_toml
    from swashlab.design.study.schema import (
        Study,
        StudyError,
        parameter_file_overrides,
        with_parameter_file,
    )

    data, _ = read_toml(path, "study")
    if parameters is not None:  # --params FILE in place of the file's [model] parameters
        data = with_parameter_file(data, parameters)
    if not isinstance(data.get("schedule"), dict):
        raise StudyError(path, "schedule", "missing or not a table (a [schedule] is required)")
    rest = {k: v for k, v in data.items() if k != "schedule"}
    rest = parameter_file_overrides(rest, Path(path).parent)  # [model] parameters = "FILE"
    Study.from_dict(rest, source=str(path), base_dir=Path(path).parent)


def _run(args: argparse.Namespace) -> int:
    _precheck(args.file, args.params)
    from swashlab.design.gaintable.table import load_schedule, run_schedule
    from swashlab.design.progress import Lines

    scheduled = load_schedule(args.file, args.params)
    record = run_schedule(scheduled, quick=args.quick, progress=Lines(sys.stderr))
    if args.json:
        print_json(record)
        return 0
    _print_rows(record)
    print(f"\n{len(record['rows'])} operating points in {record['seconds']:.1f} s")
    print(f"table: {scheduled.table_path}")
    return 0


def _print_rows(record: dict) -> None:
    units = record["units"]
    schedule = record["schedule"]
    columns = [schedule["variable"]] if schedule else []
    columns += [v["column"] for v in record["variables"]]
    columns += ["x_R_bandwidth_hz", "x_R_peak_db", "phase_margin_deg", "feasible", "status"]
    headers = [c if units[c] == "-" else f"{c} [{units[c]}]" for c in columns]
    print(table(headers, [[_fmt(row[c]) for c in columns] for row in record["rows"]]))


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return str(value)


def _export(args: argparse.Namespace) -> int:
    from swashlab.design.gaintable.table import export_table

    fmt = args.format
    if fmt is None:
        suffix = (args.out or "").rpartition(".")[2].lower() if args.out else ""
        if suffix not in ("csv", "json", "mat"):
            raise BadInput("--format: required (csv, json or mat) unless --out ends in one")
        fmt = suffix
    if args.out is not None:
        _check_out(args.out)
    path = export_table(args.result, fmt, args.out)
    print(f"wrote {path} ({fmt})")
    return 0


def _check_out(out: str) -> None:
    """``--out`` must be a file path in an existing folder, checked before any work starts."""
    path = Path(out)
    if path.is_dir():
        raise BadInput(f"--out {out}: is a folder; give a file path")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise BadInput(f"--out {out}: the folder {folder} {what}")
    if not os.access(folder, os.W_OK):
        raise BadInput(f"--out {out}: the folder {folder} is not writable")


def _evaluated(source: str, compute: Callable[[], dict]) -> dict:
    """``compute()``; a design the evaluation refuses (a non-finite state matrix from huge
    gains) is one short line naming the table file rather than a traceback."""
    from swashlab.design.study.validation import bounded

    try:
        return compute()
    except SwashlabError:
        raise
    except ValueError as exc:
        problem = bounded(str(exc).partition(": [")[0], 160)  # no matrix dump
        raise BadInput(f"{source}: its design cannot be evaluated ({problem})") from None


def import_table(args: argparse.Namespace) -> int:
    """``gaintable import``: re-evaluate a table's rows, or one interpolated design (--at)."""
    from swashlab.design.gaintable.table import interpolate, load_table, reevaluate

    data = load_table(args.table)
    if args.at is not None:
        report = _evaluated(args.table, lambda: interpolate(data, args.at))
        if args.json:
            print_json(report)
        else:
            _print_interpolated(report)
        return 0
    report = _evaluated(args.table, lambda: reevaluate(data))
    if args.json:
        print_json(report)
    else:
        variable = report["variable"]
        print(
            table(
                [variable or "row", "stable", "feasible", "max rel. difference", "worst column"],
                [
                    (
                        _fmt(r["value"]) if variable else i,
                        _fmt(r["stable"]),
                        _fmt(r["feasible"]),
                        f"{r['max_relative_difference']:.3g}",
                        r["worst_column"] or "-",
                    )
                    for i, r in enumerate(report["rows"])
                ],
            )
        )
        verdict = "reproduced" if report["reproduced"] else "NOT reproduced"
        print(
            f"\nmax relative difference {report['max_relative_difference']:.3g} "
            f"(tolerance {report['tolerance']:g}): {verdict}"
        )
    return 0 if report["reproduced"] else EXIT_NOT_REPRODUCED


def _print_interpolated(report: dict) -> None:
    lo, hi = report["between"]
    print(
        f"{report['variable']} = {report['at']:.6g} {report['unit']}: linear between "
        f"{lo:.6g} and {hi:.6g} (weight {report['weight']:.4g})"
    )
    print(
        table(
            ["variable", "value", "unit"],
            [(c, v, report["units"][c]) for c, v in report["design"].items()],
        )
    )
    print(
        f"\n{'stable' if report['stable'] else 'UNSTABLE'} "
        f"(max real pole {report['max_real_pole']:.4g} 1/s), "
        f"{'meets every constraint' if report['feasible'] else 'violates a constraint'}"
    )
    print(table(["metric", "value"], [(k, _fmt(v)) for k, v in report["metrics"].items()]))
    if report["constraints"]:
        print()
        print(
            table(
                ["constraint", "value", "min", "max", "margin", "ok"],
                [
                    (
                        c["constraint"],
                        _fmt(c["value"]),
                        "-" if c["min"] is None else _fmt(c["min"]),
                        "-" if c["max"] is None else _fmt(c["max"]),
                        _fmt(c["margin"]),
                        "yes" if c["satisfied"] else "NO",
                    )
                    for c in report["constraints"]
                ],
            )
        )
