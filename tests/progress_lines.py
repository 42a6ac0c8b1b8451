"""What the progress tests share: run a command as a user would and read its time-stamped
stderr lines as they arrive, and bound the longest silence by a few seconds of a CPU's time."""

import itertools
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["SWASHLAB", "longest_gap", "run_stamped", "texts"]

SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent))
STAMP = re.compile(r"^\[\s*([\d.]+) s\] (.*)$")


def run_stamped(args: list[str], cwd: Path | None = None) -> tuple[list, str, float, float]:
    """Run ``swashlab ARGS``: (stderr lines with their arrival times [s], stdout, wall time
    [s], the 1-minute load average at the end); a non-zero exit fails with its stderr."""
    assert SWASHLAB, "the swashlab console script is not installed"
    started = time.monotonic()
    proc = subprocess.Popen(
        [SWASHLAB, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    arrived = [(time.monotonic() - started, line.rstrip("\n")) for line in proc.stderr]
    stdout = proc.stdout.read()
    proc.wait(timeout=600)
    ended = time.monotonic() - started
    assert proc.returncode == 0, "\n".join(line for _, line in arrived)
    return arrived, stdout, ended, os.getloadavg()[0]


def texts(arrived: list[tuple[float, str]]) -> list[str]:
    """The lines' texts after their ``[   t s]`` stamps (every line must carry one)."""
    out = []
    for _, line in arrived:
        match = STAMP.match(line)
        assert match, f"an unstamped progress line: {line!r}"
        out.append(match[2])
    return out


def longest_gap(arrived: list[tuple[float, str]], ended: float, load: float) -> str:
    """Why the longest silence (from the start to the end) is longer than a few seconds of one
    core's time (5 s × load / cores when the machine is loaded beyond its cores); empty when
    it is not."""
    times = [0.0, *(t for t, _ in arrived), ended]
    worst, at = max((b - a, i) for i, (a, b) in enumerate(itertools.pairwise(times)))
    bound = 5.0 * max(1.0, load / (os.cpu_count() or 1))
    if worst <= bound:
        return ""
    before = arrived[at - 1][1] if at > 0 else "(start)"
    return f"{worst:.1f} s without output after {before!r} (bound {bound:.1f} s, load {load:.1f})"
