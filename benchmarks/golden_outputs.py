"""Record every number swashlab prints, and compare two recordings.

A refactor must not change an answer. ``record`` runs every shipped study at its quick budget,
every README command and a 10⁴-sample sweep with a given ``swashlab`` executable, in a fresh
copy of ``studies/``, and keeps what they print and write; ``compare`` checks two recordings:
text byte for byte after masking what legitimately differs (timestamps, wall-clock durations and
the report columns of them, progress heartbeats, paths, versions, sha256 of the code; never a
computed number), Parquet tables and MAT files value for value; caches, worker leases
("host pid") and Optuna's journal are not compared (:data:`SKIPPED`).

    python benchmarks/golden_outputs.py record --swashlab .venv/bin/swashlab --out /tmp/after
    python benchmarks/golden_outputs.py record --swashlab .venv/bin/swashlab \
        --pythonpath /tmp/head9pp --tree /tmp/head9 --out /tmp/before  # another tree's code
    python benchmarks/golden_outputs.py compare /tmp/before /tmp/after
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMMANDS: tuple[tuple[str, ...], ...] = (
    ("model", "show", "2mass"),
    ("model", "show", "3mass", "--param", "rotor_mass=60", "--json"),
    ("model", "ss", "2mass", "--json"),
    ("model", "simulate", "LOW_F"),
    ("kinematics", "--col", "0", "--lon", "0.015", "--lat", "0"),
    ("evaluate", "3mass", "--design", "K_ls=0.2,K_P=1,K_I=10,f2_f1=0.33", "--json", "--ss"),
    ("evaluate", "3mass", "--design", "K_ls=0.2,K_P=1,K_I=10,f2_f1=0.33"),
    ("strategies", "3mass", "--plot", "figures/strategies.png"),
    ("strategies", "3mass", "--json"),
    ("certify", "3mass", "--range", "blade_mass=±5%", "--range", "blade_stiffness=±5%"),
    *(
        step
        for study in (
            "thesis-strategies",
            "max-bandwidth",
            "max-bandwidth-extended",
            "pareto",
            "pareto-extended",
            "robust-bandwidth",
        )
        for step in (
            ("study", "run", f"studies/{study}.toml", "--quick", "--no-progress"),
            ("study", "show", f"studies/{study}.toml"),
            ("study", "show", f"studies/{study}.toml", "--json"),
            ("study", "report", f"studies/{study}.toml"),
        )
    ),
    (
        "study",
        "report",
        "studies/pareto.toml",
        "studies/pareto-extended.toml",
        "--out",
        "figures/pareto-both",
    ),
    ("sweep", "studies/robust-sweep.toml", "--samples", "10000", "--no-progress", "--json"),
    ("table", "run", "studies/gain-schedule.toml", "--quick"),
    ("export", "studies/results/gain-schedule", "--format", "csv"),
    ("export", "studies/results/gain-schedule", "--format", "json"),
    ("export", "studies/results/gain-schedule", "--format", "mat"),
    ("import", "studies/results/gain-schedule/gain-table.mat"),
    ("import", "studies/results/gain-schedule/gain-table.csv", "--at", "1.3e9", "--json"),
)

PYTHON_EXAMPLE = """
try:  # the layout after issue 9
    from swashlab.design import (BatchEvaluator, ControllerParameters, ControllerStructure,
                                 Design, evaluate)
except ImportError:  # the flat layout before it
    from swashlab.design.batch import BatchEvaluator
    from swashlab.design.controller import ControllerParameters, ControllerStructure
    from swashlab.design.evaluation import Design, evaluate
from swashlab.models import linear_model, thesis
params = thesis(blade_stiffness=1.5e4)  # as the README (3mass reads blade_*)
ss = linear_model("3mass").numeric(params)
print(ss.to_control())
design = Design("3mass", params, ControllerStructure(sca="PI"),
                ControllerParameters.default(sca_kp=1.0, sca_ki=10.0))
print(evaluate(design).channels["x_R"])
batch = BatchEvaluator("3mass", ControllerStructure(sca="PI"), params,
                       ControllerParameters.default(sca_ki=10.0), ("layshaft_ratio", "sca_kp"))
print({k: v.tolist() for k, v in sorted(batch.evaluate([[0.15, 0.5], [0.2, 1.0]]).items())})
"""

MASKS: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?([+-]\d\d:\d\d|Z)?"), "<time>"),
    (re.compile(r"\d{4}-\d\d-\d\d \d\d:\d\d(:\d\d)?( UTC)?"), "<time>"),
    # a duration in text ("in 65.6 s", "1401 ms"), not a simulated span ("30 s simulated")
    (re.compile(r"\b\d+(\.\d+)?\s?(s|ms|min)\b(?![a-z])(?! simulated)"), "<dur>"),
    (re.compile(r"\[\s*<dur>\]"), "[<dur>]"),  # progress lines pad their elapsed time
    # progress heartbeats: which iterations get a line depends on the wall clock
    (re.compile(r"^\[<dur>\] [^\n]*, iteration \d+, [^\n]*\n", re.MULTILINE), ""),
    (
        re.compile(r"\"(wall_time_s|elapsed_s|seconds|duration_s|time_s|wall_s)\": [0-9.e+-]+"),
        r'"\1": <dur>',
    ),
    (
        re.compile(
            r"\"(swashlab|casadi|numpy|scipy|optuna|control|cvxpy|python|platform|"
            r"pyarrow|matplotlib|pydantic|host|machine|code_sha256|"
            r"source_sha256)\": \"[^\"]*\""
        ),
        r'"\1": <v>',
    ),
    (re.compile(r"\"\w*seconds\w*\": [0-9.e+-]+"), '"seconds": <dur>'),
    (re.compile(r"(\"\w*seconds\w*\": )\{[^{}]*\}"), r"\1<dur>"),  # {"eig": 10.7, ...}
    (re.compile(r"\"us_per_sample\": [0-9.e+-]+"), '"us_per_sample": <µs>'),
    (re.compile(r"[0-9.]+ µs/sample"), "<µs>/sample"),
    (re.compile(r"/[\w./-]*golden[\w./-]*"), "<path>"),
    (re.compile(r'File "[^"]+", line \d+'), 'File "<path>", line <n>'),  # tracebacks
    (re.compile(r"^Matplotlib is building the font cache.*\n?", re.MULTILINE), ""),
)
"""(pattern, placeholder): timestamps, durations, versions, code hashes, paths, cache notes."""

TIMING_COLUMNS = ("time [s]",)
"""Report table columns of wall-clock seconds (not "rise [s]", "settling [s]": physics)."""
TIMING_ROWS = ("run time [s]",)
"""Report table rows (first cell) of wall-clock seconds."""
SKIPPED = (".cache/", ".config/", ".lease", "timings.json", "optuna-journal")
"""Recorded files not compared: caches under HOME (font list, compiled kernels named by the
code's hash), worker leases ("host pid"), the recorder's own timings, Optuna's journal."""
_CELL = re.compile(r"(<t[dh][^>]*>)(.*?)(</t[dh]>)")


def _mask_tables(text: str) -> str:
    """Markdown and HTML table cells under :data:`TIMING_COLUMNS` or in :data:`TIMING_ROWS`."""
    out, timing = [], set()
    for line in text.splitlines(keepends=True):
        html = bool(_CELL.search(line))
        if html:
            cells = [m[2] for m in _CELL.finditer(line)]
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
        else:
            timing = timing if line.startswith("<tbody>") else set()
            out.append(line)
            continue
        if any(c in TIMING_COLUMNS for c in cells):  # a header: the columns of what follows
            timing, masked = {k for k, c in enumerate(cells) if c in TIMING_COLUMNS}, set()
        else:
            masked = set(range(1, len(cells))) if cells[0] in TIMING_ROWS else timing
        out.append(_mask_cells(line, cells, masked, html) if masked else line)
    return "".join(out)


def _mask_cells(line: str, cells: list[str], masked: set[int], html: bool) -> str:
    if not html:
        return (
            "| " + " | ".join("<dur>" if k in masked else c for k, c in enumerate(cells)) + " |\n"
        )
    parts, end = [], 0
    for k, m in enumerate(_CELL.finditer(line)):
        parts += [line[end : m.start(2)], "<dur>" if k in masked else m[2]]
        end = m.end(2)
    return "".join(parts) + line[end:]


def mask(text: str) -> str:
    """Text with what may legitimately differ between two runs replaced by placeholders."""
    for pattern, replacement in MASKS:
        text = pattern.sub(replacement, text)
    return _mask_tables(text)


def record(swashlab: Path, out: Path, pythonpath: str | None = None, tree: Path = ROOT) -> None:
    """Run every command in a fresh copy of ``tree/studies`` under ``out/work``; keep the outputs.

    ``pythonpath`` (a folder mapping ``swashlab.models``/``swashlab.design``) runs another
    tree's code with the same executable and venv.
    """
    extra = {"PYTHONPATH": pythonpath} if pythonpath else {}
    if out.exists():
        shutil.rmtree(out)
    work = out / "work"
    shutil.copytree(tree / "studies", work / "studies", ignore=shutil.ignore_patterns("results"))
    (work / "figures").mkdir()
    log = []
    for index, args in enumerate(COMMANDS):
        start = time.perf_counter()
        done = subprocess.run(
            [str(swashlab), *args],
            cwd=work,
            capture_output=True,
            text=True,
            env={
                "PATH": "/usr/bin:/bin",
                "OPENBLAS_NUM_THREADS": "1",
                "HOME": str(out),
                "MPLBACKEND": "Agg",
                **extra,
            },
        )
        seconds = time.perf_counter() - start
        (out / f"{index:02d}.out").write_text(
            f"$ swashlab {' '.join(args)}\nexit {done.returncode}\n{done.stdout}\n--- stderr\n"
            f"{done.stderr}",
            encoding="utf-8",
        )
        log.append({"args": args, "exit": done.returncode, "seconds": round(seconds, 2)})
        print(f"{seconds:7.1f} s  exit {done.returncode}  swashlab {' '.join(args)}", flush=True)
    python = swashlab.parent / "python"
    done = subprocess.run(
        [str(python), "-c", PYTHON_EXAMPLE],
        cwd=work,
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", **extra},
    )
    (out / "python-example.out").write_text(done.stdout + done.stderr, encoding="utf-8")
    (out / "timings.json").write_text(json.dumps(log, indent=1), encoding="utf-8")


def _compare_parquet(a: Path, b: Path) -> str | None:
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.schema.remove_metadata() != tb.schema.remove_metadata():
        return "schema differs"
    return None if ta.equals(tb) else "values differ"


def _compare_mat(a: Path, b: Path) -> str | None:
    import numpy as np
    import scipy.io

    ma, mb = (scipy.io.loadmat(p) for p in (a, b))
    keys = {k for k in ma if not k.startswith("__")}
    if keys != {k for k in mb if not k.startswith("__")}:
        return "variables differ"
    for key in sorted(keys):
        va, vb = ma[key], mb[key]
        if va.dtype.kind in "fciub":
            if not np.array_equal(va, vb, equal_nan=True):
                return f"{key} differs"
        elif va.dtype.kind in "US":  # text (the record's JSON): masked, not its dtype's length
            if [mask(str(x)) for x in va.flat] != [mask(str(x)) for x in vb.flat]:
                return f"{key} differs"
        elif mask(repr(va)) != mask(repr(vb)):
            return f"{key} differs"
    return None


def compare(before: Path, after: Path) -> int:
    """Print every file that differs between two recordings; exit status 1 if any does."""
    differences = []
    names = {p.relative_to(before) for p in before.rglob("*") if p.is_file()}
    names |= {p.relative_to(after) for p in after.rglob("*") if p.is_file()}
    skipped = {name for name in names if any(part in name.as_posix() for part in SKIPPED)}
    for name in sorted(names - skipped):
        a, b = before / name, after / name
        if not (a.exists() and b.exists()):
            differences.append(f"{name}: only in {'after' if b.exists() else 'before'}")
            continue
        if a.suffix == ".parquet":
            problem = _compare_parquet(a, b)
        elif a.suffix == ".mat":
            problem = _compare_mat(a, b)
        elif a.suffix == ".png":
            problem = None if a.read_bytes() == b.read_bytes() else "image differs"
        else:
            ta, tb = (
                mask(p.read_text(encoding="utf-8", errors="replace").replace(str(root), "<root>"))
                for p, root in ((a, before.absolute()), (b, after.absolute()))
            )
            problem = None
            if ta != tb:
                line = next(
                    i
                    for i, (x, y) in enumerate(
                        zip([*ta.splitlines(), ""], [*tb.splitlines(), ""], strict=False)
                    )
                    if x != y
                )
                problem = (
                    f"line {line + 1}: {ta.splitlines()[line : line + 1]} != "
                    f"{tb.splitlines()[line : line + 1]}"
                )
        if problem:
            differences.append(f"{name}: {problem}")
    for line in differences:
        print(line)
    print(
        f"{len(names) - len(skipped)} files compared ({len(skipped)} skipped: caches, leases, "
        f"journals), {len(differences)} differ"
    )
    return 1 if differences else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    rec = commands.add_parser("record")
    rec.add_argument("--swashlab", type=Path, required=True)
    rec.add_argument("--out", type=Path, required=True)
    rec.add_argument("--pythonpath", help="PYTHONPATH for the commands (another tree's code)")
    rec.add_argument("--tree", type=Path, default=ROOT, help="checkout whose studies/ to copy")
    cmp = commands.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        record(args.swashlab.absolute(), args.out.absolute(), args.pythonpath, args.tree)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
