"""Time to the answer: the main job and the robust quick study, split by phase, against a baseline.

The main job is ``study run studies/max-bandwidth-extended.toml --quick`` then ``study report``;
the robust one ``study run studies/robust-bandwidth.toml --quick``. Each runs in a fresh copy of
``studies/`` in its own process, the baseline tree's first (``--baseline PATH``: a git worktree
of the commit to compare with, e.g. ``git worktree add /tmp/base HEAD``), then this tree's, one
after the other, so the printed ratios are measured in one run on one machine. The phases are
timed exclusively (a phase's time excludes the phases it calls): the Sobol screen, the Optuna
trials, the IPOPT solves, the robust exchange's scans, the exact re-checks (each candidate's
exact evaluation and the thesis strategies), the report; ``other`` is the rest (imports, set-up).
Each job's process CPU time (user + system) is printed beside its wall time: on a machine
shared with other work the CPU ratio is the steadier one.

    python benchmarks/bench_studies.py --baseline /tmp/base [--jobs main robust] [--repeat 2]
        [--one-core]   # also this tree without forked work (SWASHLAB_FORK=0), interleaved

This tree forks its independent work while a core is free (``swashlab.design.forking``); under
load it runs serially unless ``SWASHLAB_FORK=1`` is set for the benchmark.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOBS = {
    "main": ("max-bandwidth-extended.toml", True),
    "robust": ("robust-bandwidth.toml", False),
}
# (module, attribute or Class.method, phase): wrapped where they exist, in either tree
PHASES = [
    ("swashlab.design.optimise.search", "screen", "screen"),
    ("swashlab.design.optimise.ipopt", "screen", "screen"),
    ("swashlab.design.optimise.combined", "screen", "screen"),
    ("swashlab.design.optimise.ipopt", "sobol_screen", "screen"),
    ("swashlab.design.study.run", "screen", "screen"),
    ("swashlab.design.optimise.search", "run_optuna", "optuna"),
    ("swashlab.design.optimise.ipopt", "solve_bandwidth", "ipopt"),
    ("swashlab.design.optimise.ipopt", "solve_multi_model", "ipopt"),
    ("swashlab.design.optimise.robust", "solve_multi_model", "ipopt"),
    ("swashlab.design.optimise.ipopt", "_Formulation.__init__", "ipopt build"),
    ("swashlab.design.optimise.ipopt", "_Formulation.run", "ipopt"),
    ("swashlab.design.optimise.robust", "exchange_ipopt", "exchange scans"),
    ("swashlab.design.study.run", "StudyContext.record_design", "exact re-check"),
    ("swashlab.design.study.run", "_strategies_record", "exact re-check"),
    ("swashlab.design.optimise.robust", "usable_bandwidth", "exact re-check"),
]


def _install_timers(seconds: dict[str, float]) -> None:
    """Wrap every function of :data:`PHASES` that exists with an exclusive timer."""
    import importlib

    stack: list[list[float]] = []  # per active timer: [children's seconds]

    def timed(fn, phase):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            stack.append([0.0])
            started = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - started
                children = stack.pop()[0]
                seconds[phase] = seconds.get(phase, 0.0) + elapsed - children
                if stack:
                    stack[-1][0] += elapsed

        wrapper.__wrapped_phase__ = phase
        return wrapper

    for module_name, attr, phase in PHASES:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        owner, name = module, attr
        if "." in attr:
            cls, name = attr.split(".")
            owner = getattr(module, cls, None)
        fn = getattr(owner, name, None) if owner is not None else None
        if fn is None or hasattr(fn, "__wrapped_phase__"):
            continue
        setattr(owner, name, timed(fn, phase))


def _summary(job: str, record: dict) -> dict:
    best = record.get("best") or {}
    out = {
        "objective": next(iter((best.get("objectives") or {}).values()), None),
        "feasible": best.get("feasible"),
        "variables": best.get("variables"),
    }
    robust = record.get("robust")
    if robust:
        r = robust["robust_design"]
        out["worst_bandwidth_hz"] = r.get("worst_bandwidth_hz") or r.get("worst_x_R.bandwidth_hz")
        out["worst"] = {k: v for k, v in r.items() if k.startswith("worst_") and "sample" not in k}
        out["samples_violating"] = r["samples_violating_constraints"]
        out["samples"] = robust["samples"]
    status = record.get("optimizer_status", {})
    for key in ("optuna", "global_phase"):
        if isinstance(status.get(key), dict):
            part = status[key]
            out[key] = {k: v for k, v in part.items() if k not in ("history", "all_trials")}
    return out


def child(job: str, workdir: Path) -> None:
    """One job in this process (imported from whatever ``swashlab`` is on the path)."""
    from swashlab.design.cli import main

    seconds: dict[str, float] = {}
    _install_timers(seconds)
    study_file, report = JOBS[job]
    os.chdir(workdir)
    started = time.perf_counter()
    code = main(["study", "run", study_file, "--quick", "--no-progress"])
    if code:
        raise SystemExit(f"study run exited {code}")
    if report:
        t = time.perf_counter()
        code = main(["study", "report", study_file])
        seconds["report"] = time.perf_counter() - t
        if code:
            raise SystemExit(f"study report exited {code}")
    total = time.perf_counter() - started
    seconds["other"] = total - sum(seconds.values())
    results = sorted(workdir.glob("results/*/result.json"))
    record = json.loads(results[0].read_text())
    print(
        "BENCH-JSON "
        + json.dumps({"total": total, "phases": seconds, "result": _summary(job, record)})
    )


def _run_tree(tree: Path | None, job: str, extra_env: dict | None = None) -> dict:
    """Run ``job`` in a subprocess with ``swashlab`` from ``tree`` (None: the installed one)."""
    with tempfile.TemporaryDirectory(prefix="bench-studies-") as tmp:
        tmp_path = Path(tmp)
        env = {**os.environ, **(extra_env or {})}
        source = ROOT if tree is None else tree
        shutil.copytree(source / "studies", tmp_path / "studies", ignore=_no_results)
        if tree is not None:  # a folder mapping swashlab -> the tree, ahead of the install
            pkg = tmp_path / "pkg" / "swashlab"
            pkg.mkdir(parents=True)
            for part in ("models", "design"):
                (pkg / part).symlink_to(tree / part)
            env["PYTHONPATH"] = str(tmp_path / "pkg")
        started = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(
            [sys.executable, __file__, "--child", job, "--workdir", str(tmp_path / "studies")],
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if proc.returncode:
            raise SystemExit(f"{job} in {source} failed:\n{proc.stderr[-3000:]}")
        line = next(s for s in proc.stdout.splitlines() if s.startswith("BENCH-JSON "))
        out = json.loads(line.removeprefix("BENCH-JSON "))
        out["wall"] = wall
        out["cpu"] = cpu
        return out


def _no_results(folder: str, names: list[str]) -> list[str]:
    return ["results"] if "results" in names else []


def _print(job: str, runs: dict[str, dict]) -> None:
    phases = sorted({p for r in runs.values() for p in r["phases"]})
    labels = list(runs)
    print(f"\n{job}: " + JOBS[job][0] + " --quick" + (" + report" if JOBS[job][1] else ""))
    print(f"  {'phase':<16}" + "".join(f"{k:>14}" for k in labels))
    for p in phases:
        print(f"  {p:<16}" + "".join(f"{runs[k]['phases'].get(p, 0.0):>13.2f}s" for k in labels))
    print(f"  {'in process':<16}" + "".join(f"{runs[k]['total']:>13.2f}s" for k in labels))
    print(f"  {'wall':<16}" + "".join(f"{runs[k]['wall']:>13.2f}s" for k in labels))
    print(f"  {'cpu (user+sys)':<16}" + "".join(f"{runs[k]['cpu']:>13.2f}s" for k in labels))
    for k in labels:
        print(f"  {k}: {json.dumps(runs[k]['result'], default=str)[:1500]}")
    for k in labels:
        if k.startswith("one-core#"):
            mine = runs["this" if k == "one-core#1" else f"this#{k.removeprefix('one-core#')}"]
            share = runs[k]["wall"] / mine["wall"]
            print(f"  ratio {k}/this (wall; what the second core adds): {share:.2f}x")
    if "baseline" in runs:
        base = runs["baseline"]["wall"]
        for k in labels[1:]:
            print(f"  ratio baseline/{k} (wall): {base / runs[k]['wall']:.2f}x")
            cpu = runs["baseline"]["cpu"] / runs[k]["cpu"]
            print(f"  ratio baseline/{k} (cpu, less sensitive to the load): {cpu:.2f}x")
            mine, theirs = runs[k]["result"], runs["baseline"]["result"]
            if job == "main" and mine["objective"] is not None and theirs["objective"]:
                ok = mine["feasible"] and mine["objective"] >= theirs["objective"] * (1 - 1e-12)
                print(
                    f"  objective {k} {mine['objective']!r} Hz vs baseline "
                    f"{theirs['objective']!r} Hz: feasible and no worse: {bool(ok)}"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="a worktree of the commit to compare with")
    parser.add_argument("--jobs", nargs="+", choices=list(JOBS), default=list(JOBS))
    parser.add_argument("--repeat", type=int, default=1, help="runs of this tree per job")
    parser.add_argument(
        "--one-core",
        action="store_true",
        help="also run this tree with SWASHLAB_FORK=0 (no forked work: what the second core adds)",
    )
    parser.add_argument("--child", choices=list(JOBS), help=argparse.SUPPRESS)
    parser.add_argument("--workdir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.workdir)
        return
    print(f"load average at start: {os.getloadavg()}")
    for job in args.jobs:
        runs: dict[str, dict] = {}
        if args.baseline:
            runs["baseline"] = _run_tree(args.baseline.resolve(), job)
        for i in range(args.repeat):
            if args.one_core:
                runs[f"one-core#{i + 1}"] = _run_tree(None, job, {"SWASHLAB_FORK": "0"})
            runs["this" if i == 0 else f"this#{i + 1}"] = _run_tree(None, job)
        _print(job, runs)
        if args.repeat > 1 or args.one_core:
            same = len(
                {json.dumps(r["result"]["variables"]) for k, r in runs.items() if k != "baseline"}
            )  # the one-core runs too: forking must not change the result
            print(f"  same result on every run of this tree: {same == 1}")
    print(f"\nload average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
