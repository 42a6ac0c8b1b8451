"""``swashlab study run|worker|show|report``: declarative optimisation studies."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from swashlab.design.cli.output import print_json, table
from swashlab.design.progress import SILENT, Lines
from swashlab.design.study.schema import Study, load_study

__all__ = ["PICKED_FROM_FRONT", "front_rule", "register", "violations_text"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``swashlab study`` to the command parsers ``sub``."""
    parser = sub.add_parser("study", help="run, show and report optimisation studies")
    commands = parser.add_subparsers(
        dest="study_command",
        required=True,
        help="what to do with a study; `swashlab study COMMAND --help` for its arguments",
    )
    run = commands.add_parser("run", help="run (or resume) a study file")
    run.add_argument("file", help="study file (TOML)")
    run.add_argument(
        "--quick",
        action="store_true",
        help="the study's reduced budget (quick_trials, quick_starts)",
    )
    run.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress lines on stderr (best so far, feasible count, IPOPT starts, ETA)",
    )
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="N local worker processes on the study's storage: the search, the IPOPT starts"
        " and one record shared (default: one process, no sharing)",
    )
    run.set_defaults(run=_run)
    worker = commands.add_parser(
        "worker", help="one more worker on a study's storage (any machine reaching it)"
    )
    worker.add_argument("file", help="study file (TOML)")
    worker.add_argument("--quick", action="store_true", help="the study's reduced budget")
    worker.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    worker.add_argument(
        "--slot", type=int, default=1, help="preferred worker slot (its sampler stream)"
    )
    worker.set_defaults(run=_worker)
    show = commands.add_parser("show", help="the best design, its metrics and status")
    show.add_argument("file", help="study file, or the study's results folder")
    show.add_argument("--json", action="store_true", help="the whole record as JSON")
    show.set_defaults(run=_show)
    report = commands.add_parser("report", help="a Markdown/HTML report folder with plots")
    report.add_argument(
        "files", nargs="+", help="study file(s); further studies' fronts/designs are overlaid"
    )
    report.add_argument("--out", help="report folder (default: <results>/report)")
    report.set_defaults(run=_report)


def _study_or_results(target: str) -> tuple[Study | None, Path]:
    path = Path(target)
    if path.is_dir():
        return None, path
    study = load_study(path)
    return study, study.results_dir


def _run(args: argparse.Namespace) -> int:
    study = load_study(args.file)  # a bad file is refused before the heavy imports below
    progress = SILENT if args.no_progress else Lines(sys.stderr)
    progress.note(f"study {study.study.name}: {study.optimizer.method}; loading the solvers")
    from swashlab.design.study.run import run_study

    accept = None
    if study.acceptance is not None:
        from swashlab.design.verify.nonlinear import accept_design as accept
    if args.workers is not None:
        from swashlab.design.study.workers import run_workers

        record = run_workers(
            study, args.workers, quick=args.quick, progress=progress, accept=accept
        )
    else:
        record = run_study(study, quick=args.quick, progress=progress, accept=accept)
    progress.note(f"study {study.study.name}: done in {record['seconds']:.1f} s")
    _print_summary(record)
    print(f"\nresult: {study.results_dir / 'result.json'}")
    return 0


def _worker(args: argparse.Namespace) -> int:
    from swashlab.design.study.workers import run_worker

    study = load_study(args.file)
    progress = SILENT if args.no_progress else Lines(sys.stderr)
    accept = None
    if study.acceptance is not None:
        from swashlab.design.verify.nonlinear import accept_design as accept
    done = run_worker(study, quick=args.quick, slot=args.slot, progress=progress, accept=accept)
    if done["record"] is not None:
        print(f"worker slot {done['slot']}: wrote the record {study.results_dir / 'result.json'}")
    else:
        from swashlab.design.optimise.tasks import holder_text

        by = done["written_by"]
        print(
            f"worker slot {done['slot']}: the record was written by {holder_text(by)}:"
            f" {by.get('record', '')}"
        )
    return 0


def _print_summary(record: dict) -> None:
    best = record.get("best")
    print(
        f"study {record['provenance']['study_name']} ({record['model']}, {record['structure']})"
        f" in {record['seconds']:.1f} s"
    )
    status = record["optimizer_status"]
    if "optuna" in status:
        o = status["optuna"]
        print(
            f"optuna: {o['trials_complete']} trials complete, {o['trials_feasible']} feasible,"
            f" {o['seconds']:.1f} s"
        )
    if "global_phase" in status:  # the quick budget's screen in place of the trials
        g = status["global_phase"]
        print(
            f"global phase: {g['method']}, {g.get('samples', 0)} designs,"
            f" {g.get('feasible', 0)} feasible, {g.get('seconds', 0.0):.1f} s"
        )
    if "ipopt" in status:
        for s in status["ipopt"]["starts"]:
            print(
                f"ipopt start: {s['status']}, {s['iterations']} iterations, "
                f"{s['seconds']:.2f} s, bandwidth {s['bandwidth_hz']:.4g} Hz"
                + (f" ({s['reason']})" if s["reason"] else "")
            )
    front = status.get("optuna", {}).get("pareto")
    if front:
        _print_front(record, front)
    if best is None:
        print("no design evaluated")
        return
    print(f"\nbest design ({best['source']}; {'feasible' if best['feasible'] else 'INFEASIBLE'}):")
    if front:
        print(f"chosen by: {front_rule(record)}")
    print(table(["variable", "value"], list(best["variables"].items())))
    if best["objectives"]:
        print(table(["objective", "value"], _objective_rows(record)))
    if best["constraints"]:
        print(
            table(
                ["constraint", "value", "min", "max", "ok"],
                [
                    (
                        r["constraint"],
                        r["value"],
                        _fmt(r["min"]),
                        _fmt(r["max"]),
                        "yes" if r["satisfied"] else "NO",
                    )
                    for r in best["constraints"]
                ],
            )
        )
    robust = record.get("robust")
    if robust:
        _print_robust(robust)
    strategies = record.get("thesis_strategies")
    if strategies:
        print("\nthesis strategies (rotor output):")
        print(
            table(
                ["strategy", "SCA", "f2/f1", "bw [Hz]", "peak [dB]", "within limits", "dominated"],
                [
                    (
                        s["strategy"],
                        s["sca"],
                        s["f2_f1"],
                        _fmt(s["bandwidth_hz"]),
                        _fmt(s["peak_db"]),
                        s["within_physical_limits"],
                        s.get("dominated_by_best", "-"),
                    )
                    for s in strategies
                ],
            )
        )


PICKED_FROM_FRONT = 8
"""How many of the front's points the study re-evaluates exactly to name one design
(``_pick_best``'s limit in :mod:`swashlab.design.study.run`)."""


def front_rule(record: dict) -> str:
    """The rule that names one design of a Pareto front, in words."""
    objectives = record["study"].get("objectives", [])
    first = f"{objectives[0]['metric']}({objectives[0]['output']})" if objectives else "?"
    direction = "highest" if objectives and objectives[0]["direction"] == "maximize" else "lowest"
    front = record["optimizer_status"]["optuna"]["pareto"]
    feasible = [p for p in front if p["feasible"]] or front
    looked = min(len(feasible), PICKED_FROM_FRONT)
    return (
        f"the {direction} {first} (the first objective) among the first {looked} of the front's"
        f" {len(feasible)} {'feasible ' if feasible is not front else ''}points, re-evaluated"
        " exactly, feasible first; every point of the front is a trade-off, none is worse"
    )


def _print_front(record: dict, front: list[dict]) -> None:
    objectives = [f"{o['metric']}({o['output']})" for o in record["study"].get("objectives", [])]
    names = list(front[0]["variables"]) if front else []
    print(f"\nPareto front ({len(front)} points, search values; 'best design' below is one):")
    rows = [
        (i, *p["objectives"], *(p["variables"][n] for n in names), "yes" if p["feasible"] else "NO")
        for i, p in enumerate(front, start=1)
    ]
    print(table(["#", *objectives, *names, "feasible"], rows))


def _objective_rows(record: dict) -> list[tuple]:
    """The best design's objectives; a robust record's as nominal, 1 cm and worst case."""
    best, robust = record["best"], record.get("robust")
    if not robust:
        return list(best["objectives"].items())
    design = robust["robust_design"]
    rows = []
    for label, value in best["objectives"].items():
        key = next((k[len("nominal_") :] for k in design if k.startswith("nominal_")), None)
        worst = design.get(f"worst_{key}") if key else None
        usable = design.get(f"nominal_usable_{key}") if key else None
        rows.append((f"{label}, nominal plant (small signal)", value))
        if usable is not None:
            rows.append((f"{label}, nominal plant, 1 cm sine within the usage limits", usable))
        if worst is not None:
            rows.append(
                (f"{label}, worst case over {robust['samples']} samples (chosen on this)", worst)
            )
    return rows


def _print_robust(robust: dict) -> None:
    key = next(
        k[len("worst_") :]
        for k in robust["robust_design"]
        if k.startswith("worst_") and k not in ("worst_sample",) and "feasible" not in k
    )
    print(
        f"\nrobustness over {robust['samples']} plant samples"
        f" (usage limits at {robust.get('usage_at', 'each_sample').replace('_', ' ')} bandwidth):"
    )
    rows = []
    for label in ("robust_design", "nominal_optimum"):
        entry = robust.get(label)
        if entry:
            rows.append(
                (
                    label.replace("_", " "),
                    _fmt(entry["nominal_" + key]),
                    _fmt(entry.get("nominal_usable_" + key)),
                    _fmt(entry["worst_" + key]),
                    entry["samples_violating_constraints"],
                )
            )
    print(
        table(
            ["design", "nominal bw [Hz]", "1 cm bw [Hz]", "worst bw [Hz]", "samples violating"],
            rows,
        )
    )
    for label in ("robust_design", "nominal_optimum"):
        entry = robust.get(label) or {}
        if entry.get("samples_violating_constraints"):
            print(f"{label.replace('_', ' ')} violates: {violations_text(entry)}")
    if "worst_case_gain" in robust:
        print(
            f"worst-case gain {_fmt(robust['worst_case_gain'])} Hz; cost at nominal"
            f" {_fmt(robust['cost_at_nominal'])} Hz (1 cm bandwidth)"
        )


def violations_text(entry: dict) -> str:
    """Which constraint fails on how many samples, and on which samples (the first ten)."""
    counts = entry.get("violations_by_constraint")
    if counts is None:  # a record from before issue 14
        return f"{entry['samples_violating_constraints']} samples (constraints not recorded)"
    parts = [f"{label} on {n} sample{'s' * (n != 1)}" for label, n in counts.items()]
    samples = entry.get("violating_samples", [])
    listed = "; ".join(
        f"sample {s['sample']}: {', '.join(s['constraints'])}" for s in samples[:10]
    ) + ("; …" if len(samples) > 10 else "")
    return f"{', '.join(parts)} ({listed})"


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _show(args: argparse.Namespace) -> int:
    from swashlab.design.study.run import load_result

    _, results = _study_or_results(args.file)
    record = load_result(results)
    if args.json:
        print_json(record)
    else:
        _print_summary(record)
    return 0


def _report(args: argparse.Namespace) -> int:
    from swashlab.design.report import write_report
    from swashlab.design.study.run import load_result

    pairs = [_study_or_results(f) for f in args.files]
    records = [load_result(results) for _, results in pairs]
    out = Path(args.out) if args.out else pairs[0][1] / "report"
    path = write_report(records, out)
    print(f"report: {path}")
    return 0
