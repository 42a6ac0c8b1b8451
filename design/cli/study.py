"""``swashlab study run|show|report``: declarative optimisation studies."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from swashlab.design.cli.output import print_json, table
from swashlab.design.study.schema import Study, load_study

__all__ = ["register"]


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
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(run=_run)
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
    from swashlab.design.study.run import run_study

    study = load_study(args.file)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(
            total=study.optimizer.trial_budget(args.quick),
            unit="trial",
            desc=study.study.name,
            file=sys.stderr,
            leave=False,
        )

    def progress(done, total, optuna_study):
        if bar is None:
            return
        bar.total = total
        bar.n = done
        if optuna_study is not None and len(optuna_study.directions) == 1:
            feasible = [
                t.values[0]
                for t in optuna_study.get_trials(deepcopy=False)
                if t.state.name == "COMPLETE"
                and all(c <= 0 for c in t.user_attrs.get("constraints", [1]))
            ]
            if feasible:
                best = (
                    max(feasible)
                    if optuna_study.directions[0].name == "MAXIMIZE"
                    else min(feasible)
                )
                bar.set_postfix(best=f"{best:.4g}")
        bar.refresh()

    record = run_study(study, quick=args.quick, progress=progress)
    if bar is not None:
        bar.close()
    _print_summary(record)
    print(f"\nresult: {study.results_dir / 'result.json'}")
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
    if "ipopt" in status:
        for s in status["ipopt"]["starts"]:
            print(
                f"ipopt start: {s['status']}, {s['iterations']} iterations, "
                f"{s['seconds']:.2f} s, bandwidth {s['bandwidth_hz']:.4g} Hz"
                + (f" ({s['reason']})" if s["reason"] else "")
            )
    if best is None:
        print("no design evaluated")
        return
    print(f"\nbest design ({best['source']}; {'feasible' if best['feasible'] else 'INFEASIBLE'}):")
    print(table(["variable", "value"], list(best["variables"].items())))
    if best["objectives"]:
        print(table(["objective", "value"], list(best["objectives"].items())))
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
    if "worst_case_gain" in robust:
        print(
            f"worst-case gain {_fmt(robust['worst_case_gain'])} Hz; cost at nominal"
            f" {_fmt(robust['cost_at_nominal'])} Hz (1 cm bandwidth)"
        )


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
