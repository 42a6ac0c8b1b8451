"""Benchmark of the command line's start-up (issue 14, finding 6).

Run from the repository root::

    python benchmarks/bench_cli_start.py [--swashlab .venv-test/bin/swashlab] [--repeat 7]

Times ``swashlab --help`` and ``swashlab model show 2mass`` (wall seconds, the median and the
fastest of ``--repeat`` fresh processes) and, with ``python -X importtime``, lists which heavy
packages (casadi, optuna, matplotlib, cvxpy, pyarrow, numpy, scipy) each command line loads.
The wall times depend on the machine's load; the import list does not. Target: ``--help``
under 0.5 s on an idle machine, loading none of them.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("casadi", "optuna", "matplotlib", "cvxpy", "pyarrow", "numpy", "scipy")
LINES = (("--help",), ("model", "show", "2mass"))


def wall_seconds(swashlab: str, args: tuple[str, ...], repeat: int) -> list[float]:
    """Wall time of ``repeat`` fresh runs of ``swashlab args`` [s]."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run([swashlab, *args], check=True, capture_output=True)
        times.append(time.perf_counter() - started)
    return times


def heavy_imports(python: str, args: tuple[str, ...]) -> list[str]:
    """The :data:`HEAVY` top-level packages ``swashlab args`` imports (``-X importtime``)."""
    code = "import sys; from swashlab.design.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run(
        [python, "-X", "importtime", "-c", code, *args], capture_output=True, text=True
    )
    loaded = set(re.findall(r"\|\s+(\w+)\s*$", proc.stderr, flags=re.M))
    return [name for name in HEAVY if name in loaded]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(sys.executable).parent / "swashlab"
    parser.add_argument("--swashlab", default=str(default), help="the console script to time")
    parser.add_argument("--repeat", type=int, default=7, help="fresh processes per command line")
    args = parser.parse_args()
    python = str(Path(args.swashlab).parent / "python")
    print(f"{'command line':28}  {'median [s]':>10}  {'fastest [s]':>11}  heavy imports")
    for line in LINES:
        times = wall_seconds(args.swashlab, line, args.repeat)
        heavy = ", ".join(heavy_imports(python, line)) or "none"
        text = "swashlab " + " ".join(line)
        print(f"{text:28}  {statistics.median(times):10.3f}  {min(times):11.3f}  {heavy}")


if __name__ == "__main__":
    main()
