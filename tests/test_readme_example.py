"""The README's Python example runs as printed (a user copies it first)."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _readme_python() -> str:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert len(blocks) == 1, "the README has one Python example"
    return blocks[0]


def test_readme_python_example_runs_and_gives_finite_metrics() -> None:
    probe = (
        _readme_python()
        + "\nimport json\nprint(json.dumps({k: [float(x) for x in v] for k, v in metrics.items()"
        + " if getattr(v, 'ndim', 0) == 1 and v.dtype.kind == 'f'}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert done.returncode == 0, done.stderr[-2000:]

    metrics = json.loads(done.stdout.strip().splitlines()[-1])
    bandwidths = [v for k, v in metrics.items() if "bandwidth" in k]
    assert bandwidths, sorted(metrics)
    # two designs in, two finite bandwidths (Hz) out, inside the physical 0.1-100 Hz band
    assert all(
        len(v) == 2 and all(0.1 < x < 100 and math.isfinite(x) for x in v) for v in bandwidths
    )
