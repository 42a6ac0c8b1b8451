"""Shared pieces of the fuzz suite: the shipped files, a one-row gain table, and the check
that a command refused its input cleanly (exit 2, one line naming the file or flag, no
traceback, nothing written)."""

from __future__ import annotations

import os
from pathlib import Path

from swashlab.design.cli import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"
STUDY = STUDIES / "max-bandwidth.toml"
SWEEP = STUDIES / "robust-sweep.toml"
SCHEDULE = STUDIES / "gain-schedule.toml"


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its size and modification time (ns)."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            st = path.lstat()
            out[str(path.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def refused(capsys, argv: list[str], names: str | tuple[str, ...], root: Path) -> str:
    """Run ``swashlab argv`` in-process; assert a clean refusal naming ``names``; the line."""
    capsys.readouterr()
    before = tree(root)
    code = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, (code, err[-2000:])
    assert "Traceback" not in err
    assert len(lines) == 1, err[-2000:]
    assert out == ""
    for name in (names,) if isinstance(names, str) else names:
        assert name in lines[0], (name, lines[0])
    assert tree(root) == before
    return lines[0]
