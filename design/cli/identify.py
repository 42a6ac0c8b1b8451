"""``swashlab identify FILE``: fit plant parameters (and the missing lag) to bench data."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from swashlab.design.cli.arguments import add_no_progress
from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import print_json, table

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab identify`` to the command parsers ``sub``."""
    parser = sub.add_parser(
        "identify", help="identify plant parameters from bench Bode points or time logs"
    )
    parser.add_argument("file", help="identification file (TOML, see docs/identify-format.md)")
    add_number(
        parser,
        "--next-tests",
        "next_tests",
        "propose the K bench tests that most shrink the intervals (D-optimal)",
        default=0,
        integer=True,
        metavar="K",
    )
    parser.add_argument("--out", default=None, help="output folder (default: the file's results)")
    parser.add_argument("--json", action="store_true", help="print the record as JSON")
    add_no_progress(parser, "each candidate structure and IPOPT start")
    parser.set_defaults(run=_run)


def _run(args: argparse.Namespace) -> int:
    from swashlab.design.progress import SILENT, Lines

    progress = SILENT if args.no_progress else Lines(sys.stderr)  # lines after the checks
    from swashlab.design.identify.record import record_data, write_log_outputs, write_outputs
    from swashlab.design.identify.run import LogIdentification, identify

    outcome = identify(args.file, next_count=args.next_tests, progress=progress)
    folder = Path(args.out).resolve() if args.out else outcome.results_dir
    progress.note(f"identify: writing the parameter set, record and report to {folder}")
    if isinstance(outcome, LogIdentification):
        return _log_result(outcome, write_log_outputs(outcome, folder), args.json)
    paths = write_outputs(outcome, folder)
    if args.json:
        print_json({**record_data(outcome), "outputs": {k: str(v) for k, v in paths.items()}})
        return 0
    rows = []
    for i, c in enumerate(outcome.candidates):
        f = c.fit
        val = (
            "-"
            if c.validation_error is None
            else (
                f"{np.abs(c.validation_error[0]).max():.3f} dB / "
                f"{np.abs(c.validation_error[1]).max():.2f} deg"
            )
        )
        rows.append(
            [
                ("* " if i == outcome.selected else "  ") + f.structure.label,
                f.k,
                f"{f.aic:.2f}",
                f"{f.bic:.2f}",
                f"{np.abs(c.fit_error[0]).max():.3f} dB / {np.abs(c.fit_error[1]).max():.2f} deg",
                val,
                f.status,
            ]
        )
    print(
        table(
            ["additions", "k", "AIC", "BIC", "max fit error", "max validation error", "IPOPT"], rows
        )
    )
    best = outcome.best.fit
    print(f"\nselected ({outcome.spec.identify.selection}): {best.structure.label}")
    print(
        table(
            ["parameter", "value", "unit", "95% interval"],
            [
                [
                    p.name,
                    best.values[p.name],
                    p.unit,
                    f"[{best.intervals[p.name][0]:.6g}, {best.intervals[p.name][1]:.6g}]",
                ]
                for p in best.structure.free
            ],
        )
    )
    for t in outcome.proposals:
        after = "; ".join(f"{k} [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in t.intervals.items())
        print(f"next test: {t.label}; predicted 95% intervals after it: {after}")
    print(f"\nwrote {paths['parameters']}, {paths['record'].name}, {paths['report'].name}")
    return 0


def _log_result(outcome, paths: dict[str, Path], as_json: bool) -> int:
    fit = outcome.fit
    if as_json:  # the record (every candidate structure), as for a response fit
        from swashlab.design.identify.record import log_record_data

        outputs = {k: str(v) for k, v in paths.items()}
        print_json({**log_record_data(outcome), "status": fit.status, "outputs": outputs})
        return 0
    units = {f.name: f.unit for f in outcome.problem.free}
    print(
        f"time-domain fit ({outcome.samples_used} samples): {fit.status}, "
        f"{fit.iterations} iterations"
    )
    print(
        table(
            ["parameter", "value", "unit", "95% interval"],
            [
                [n, v, units[n], f"[{fit.intervals[n][0]:.6g}, {fit.intervals[n][1]:.6g}]"]
                for n, v in fit.values.items()
            ],
        )
    )
    if len(outcome.candidates) > 1:
        print(
            table(
                ["structure", "k", "AIC", "BIC", "validation RMS [um]", "IPOPT per start"],
                [
                    [
                        c.label + (" *" if i == outcome.selected else ""),
                        c.fit.k,
                        f"{c.fit.aic:.1f}",
                        f"{c.fit.bic:.1f}",
                        "-" if c.validation_rms_m is None else f"{1e6 * c.validation_rms_m:.2f}",
                        ", ".join(c.fit.start_statuses),
                    ]
                    for i, c in enumerate(outcome.candidates)
                ],
            )
        )
        chosen = outcome.candidates[outcome.selected].label
        print(f"selected by {outcome.spec.identify.selection}: {chosen}")
    print(f"\nwrote {paths['parameters']}, {paths['record'].name}, {paths['report'].name}")
    return 0
