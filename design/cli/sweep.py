"""``swashlab sweep FILE``: a parameter-range robustness sweep of one design."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from swashlab.design.cli.arguments import add_no_progress, add_parameter_set
from swashlab.design.cli.numbers import add_number
from swashlab.design.cli.output import print_json, table
from swashlab.design.limits import RANGES
from swashlab.models.errors import BadInput

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab sweep`` to the command parsers ``sub``."""
    parser = sub.add_parser(
        "sweep",
        help="robustness sweep of a design over plant-parameter ranges",
        description="Sample the ranges of a sweep file, evaluate the design at every sample and "
        "write samples.parquet, summary.json/.md and plots into the sweep's results folder.",
    )
    parser.add_argument("file", help="sweep file (TOML, see docs/sweep-format.md)")
    parser.add_argument(
        "--samples",
        type=int,
        help="override [sweep] samples (sobol, lhs, montecarlo)",
    )
    add_no_progress(parser, "chunks done, samples/s, worst cases, ETA")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--heatmap",
        nargs=3,
        metavar=("METRIC", "PARAM_X", "PARAM_Y"),
        help="median METRIC per bin over two swept parameters (default x_R.peak_db over the "
        "first two); redrawn from the stored samples when the sweep is unchanged",
    )
    parser.add_argument(
        "--engine",
        choices=("fast", "batch"),
        default="fast",
        help="fast: shared eigen-decomposition, compiled matrices (default); batch: "
        "BatchEvaluator as is (slower, same numbers)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="chunks evaluated at once (default: 2 on a 2-core machine; 1e6 samples take "
        "50-55 s with 2 threads, ~90 s with 1, measured here)",
    )
    parser.add_argument("--chunk", type=int, default=4096, help="samples per chunk (default 4096)")
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="evaluate the chunks on a Dask cluster instead of threads: a running scheduler "
        "(tcp://host:8786) or local:N (N worker processes started here); needs "
        '"swashlab[dask]"',
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--study",
        metavar="FILE",
        help="sweep this study's best design instead of the file's [design] (its constraints "
        "define the yield unless the sweep file has its own)",
    )
    source.add_argument(
        "--table", metavar="FILE", help="sweep a gain-table row (CSV, JSON or MAT; see --row)"
    )
    add_number(parser, "--row", "row", "gain-table row for --table (0)", default=0, integer=True)
    parser.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help="change one design value (K_ls=0.3, K_P=1.2, blade_mass=45, ...); repeatable",
    )
    add_parameter_set(parser, param=False, wins="the design's own values and --set win")
    parser.set_defaults(run=_run)


def _overrides(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise BadInput(f"--set: expected NAME=VALUE, got {item!r}")
        try:
            value = float(text)
        except ValueError:
            raise BadInput(f"--set {name.strip()}: not a number: {text!r}") from None
        out[name.strip()] = RANGES["value"].check(f"--set {name.strip()}", value)
    return out


def _check_counts(args: argparse.Namespace) -> None:
    """The count flags against their limits (:mod:`swashlab.design.limits`), before any work."""
    from swashlab.design.limits import MAX_CHUNK, MAX_SWEEP_SAMPLES, MAX_WORKERS

    bounds = {"threads": MAX_WORKERS, "chunk": MAX_CHUNK, "samples": MAX_SWEEP_SAMPLES}
    for name, most in bounds.items():
        value = getattr(args, name)
        if value is None:
            continue
        if value < 1:
            raise BadInput(f"--{name}: must be a positive integer, got {value}")
        if value > most:
            raise BadInput(f"--{name}: at most {most}, got {value}")


def _precheck(path: str, design: dict | None, parameters: str | None) -> None:
    """The file read, its tables and its parameter set (``--params`` or ``[model]
    parameters``) validated before the sweep engine (CasADi, SciPy) is imported, so that a bad
    file is refused in about a second (``load_sweep`` checks again)."""
    from swashlab.design.records import read_toml
    from swashlab.design.robustness.sweep.schema import SweepFile, issue_message
    from swashlab.design.study.validation import validate_file
    from swashlab.models.parameter_files import read_parameter_file

    data, _ = read_toml(path, "sweep")
    if design is not None and isinstance(data, dict):
        data = {**data, "design": design}
    if parameters is not None and isinstance(data, dict):
        data = {**data, "model": {"parameters": parameters}}
    plan = validate_file(SweepFile, data, str(path), "sweep", issue_message)
    if plan.model is not None:
        folder = Path() if parameters is not None else Path(path).parent
        read_parameter_file(folder / plan.model.parameters)


def _run(args: argparse.Namespace) -> int:
    _check_counts(args)
    design = None
    if args.study:
        design = {"study": args.study}
    elif args.table:
        design = {"table": args.table, "row": args.row}
    elif args.row:
        raise BadInput("--row: only with --table")
    overrides = _overrides(args.set)
    _precheck(args.file, design, args.params)
    from swashlab.design.progress import SILENT, Lines

    progress = SILENT if args.no_progress else Lines(sys.stderr)  # lines after the checks
    from swashlab.design.robustness import sweep as sw

    sweep = sw.load_sweep(args.file, design=design, overrides=overrides, parameters=args.params)
    if args.samples is not None:
        sweep = sweep.with_samples(args.samples)
    heatmap = sw.check_heatmap(sweep, args.heatmap) if args.heatmap else None
    stored = sw.load_summary(sweep.results_dir)
    if heatmap is not None and sw.matches(sweep, stored, args.engine):
        assert stored is not None
        sw.heatmap_from_samples(sweep.results_dir, heatmap, stored)
        summary = stored
    else:
        summary = sw.run_sweep(
            sweep,
            progress=progress,
            heatmap=heatmap,
            engine=args.engine,
            chunk=args.chunk,
            threads=args.threads,
            dask=args.dask,
        )
    if args.json:
        print_json(summary)
        return 0
    _print_summary(summary, sweep.results_dir)
    return 0


def _print_summary(summary: dict, results: Path) -> None:
    from swashlab.design.robustness.sweep import (
        format_value,
        json_number,
        plot_files,
        summary_rows,
    )

    s, d, y = summary["sweep"], summary["design"], summary["yield"]
    t = summary["timing"]
    print(
        f"sweep {s['name']} ({d['kind']}, {d['structure']}): {s['sampler']}, {s['samples']} "
        f"samples + nominal, {t['seconds']:.1f} s ({t['us_per_sample']:.1f} µs/sample)"
    )
    if d.get("stale"):
        print("warning: the study file changed since its result; re-run the study")
    print(
        f"stable {summary['stable_fraction']:.4%}, yield {y['fraction']:.4%} "
        f"(constraints: {y['constraints_from']})"
    )
    print()
    print(table(["metric", "nominal", "p5", "p50", "p95", "worst"], summary_rows(summary)))
    if y["constraints"]:
        print()
        print(
            table(
                ["constraint", "min", "max", "satisfied by"],
                [
                    (
                        c["constraint"],
                        format_value(c["min"]),
                        format_value(c["max"]),
                        f"{c['fraction_satisfied']:.4%}",
                    )
                    for c in y["constraints"]
                ],
            )
        )
    print("\nworst cases (stable samples):")
    for key, w in summary["worst_case"].items():
        params = ", ".join(f"{k}={format_value(v, 6)}" for k, v in w["parameters"].items())
        value = format_value(json_number(w["value"]), 6)
        print(f"  {key}: {value} at sample {w['sample']} ({params})")
    print(f"\nresults: {results}")
    for name in (summary["files"]["samples"], "summary.md", *plot_files(summary)):
        print(f"  {name}")
