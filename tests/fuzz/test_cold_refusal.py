"""A bad file is refused before the heavy libraries load: a deterministic proxy for "no input
makes swashlab run longer than 5 s before refusing it" (CasADi, Optuna, SciPy and matplotlib
take seconds to import on a loaded machine; the refusal itself takes milliseconds)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from fuzzkit import SCHEDULE, STUDY, SWEEP

HEAVY = ("casadi", "optuna", "scipy", "matplotlib", "cvxpy", "pyarrow")

_PROBE = """
import json, sys
from swashlab.design.cli import main
code = main(sys.argv[1:])
print(json.dumps([code, [m for m in {heavy!r} if m in sys.modules]]))
"""


def _bad(path: Path, key: str, value: str, tmp: Path) -> Path:
    """``path`` with the first ``key = ...`` line's value replaced by ``value``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    i = next(i for i, line in enumerate(lines) if line.split("=")[0].strip() == key)
    lines[i] = f"{key} = {value}"
    out = tmp / f"bad-{path.name}"
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


CASES = {
    "study run: a string for a number": (["study", "run"], STUDY, "seed", '"zzz"'),
    "sweep: a string for samples": (["sweep"], SWEEP, "samples", '"zzz"'),
    "table run: a string for trials": (["table", "run"], SCHEDULE, "seed", "nan"),
    "study run: a 5 MB file": (["study", "run"], None, "", ""),
    "table run: no [schedule]": (["table", "run"], STUDY, "seed", "1"),
}


@pytest.mark.parametrize("command, source, key, value", CASES.values(), ids=list(CASES))
def test_bad_file_is_refused_before_heavy_imports(tmp_path, command, source, key, value):
    if source is None:
        path = tmp_path / "big.toml"
        path.write_text("# " + "x" * 5_000_000 + "\n", encoding="utf-8")
    else:
        path = _bad(source, key, value, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE.format(heavy=HEAVY), *command, str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    code, loaded = json.loads(proc.stdout.splitlines()[-1])
    assert code == 2, proc.stderr
    assert len(proc.stderr.splitlines()) == 1 and str(path) in proc.stderr, proc.stderr
    assert loaded == [], f"refused only after importing {loaded}"
