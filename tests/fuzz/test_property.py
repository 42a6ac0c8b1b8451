"""Random mutations of the shipped study, sweep and schedule files: each is either accepted
(and a study or sweep then runs at a tiny budget) or refused cleanly (exit 2, one line naming
the file, no traceback, nothing written)."""

from __future__ import annotations

import re
import shutil
import tempfile
from pathlib import Path

import pytest
from fuzzkit import SCHEDULE, STUDIES, STUDY, SWEEP, refused, tree
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swashlab.design.cli import main
from swashlab.models.errors import SwashlabError

SNIPPETS = [
    "",
    "=",
    "[",
    "]",
    '"',
    "#",
    "\n",
    "0",
    "-1",
    "1e999",
    "nan",
    "x",
    "[[variables]]",
    "[study]",
    "trials = 5",
    "name = 1",
    ",",
    "{",
    "\ufeff",
    "\x00",
    "é",
]
SETTINGS = settings(
    max_examples=8,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


_NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d*)?([eE][-+]?\d+)?(?![\w.])")
NUMBERS = ["0", "-1", "1", "0.5", "2", "1e9", "1e-9", "3.0", "100"]
"""What a number of the file may become: often still a valid file, a different problem."""


@st.composite
def mutated(draw, path: Path) -> str:
    """The text of ``path`` with one to three random edits (cut, insert, swap of lines, or a
    number changed, which keeps many files valid so that they run)."""
    text = path.read_text(encoding="utf-8")
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["number", "cut", "insert", "swap"]))
        numbers = list(_NUMBER.finditer(text))
        if kind == "number" and numbers:
            m = numbers[draw(st.integers(0, len(numbers) - 1))]
            text = text[: m.start()] + draw(st.sampled_from(NUMBERS)) + text[m.end() :]
        elif kind == "cut":
            text = text[:at] + text[at + draw(st.integers(1, 40)) :]
        elif kind == "insert":
            text = text[:at] + draw(st.sampled_from(SNIPPETS)) + text[at:]
        else:
            lines = text.splitlines()
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines) + "\n"
    return text


def _refused_or(capsys, argv, path: Path, root: Path, accepted) -> None:
    """``accepted()`` if the file loads, else the command must refuse it cleanly."""
    try:
        accepted()
    except SwashlabError:
        refused(capsys, argv, str(path), root)


@SETTINGS
@given(text=mutated(STUDY))
def test_mutated_study_runs_or_is_refused(capsys, text):
    from swashlab.design.study.run import run_study
    from swashlab.design.study.schema import Study, load_study

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        path = root / "study.toml"
        path.write_text(text, encoding="utf-8")

        def accepted():
            data = load_study(path).to_dict()
            data["study"]["results"] = str(root / "out")
            data["optimizer"] = {"method": "none"}
            data.pop("compare", None)
            record = run_study(Study.from_dict(data))
            assert record["best"] is not None

        _refused_or(capsys, ["study", "run", str(path)], path, root, accepted)


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory) -> Path:
    """The sweep's design study with a (start-values) result, as the sweep file expects."""
    from swashlab.design.study.run import run_study
    from swashlab.design.study.schema import Study, load_study

    folder = tmp_path_factory.mktemp("sweep")
    shutil.copy(STUDIES / "max-bandwidth-extended.toml", folder)
    data = load_study(folder / "max-bandwidth-extended.toml").to_dict()
    data["study"]["results"] = str(folder / "results" / "max-bandwidth-extended")
    data["optimizer"] = {"method": "none"}
    data.pop("compare", None)
    run_study(Study.from_dict(data))
    return folder


@SETTINGS
@given(text=mutated(SWEEP))
def test_mutated_sweep_runs_or_is_refused(capsys, sweep_folder, text):
    from swashlab.design.robustness import sweep as sw

    path = sweep_folder / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    before = tree(sweep_folder)
    try:
        sw.load_sweep(path)
    except SwashlabError:
        refused(capsys, ["sweep", str(path)], str(path), sweep_folder)
        return
    argv = ["sweep", str(path), "--no-progress", "--samples", "8", "--threads", "1"]
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code == 0 or (code == 2 and len(err.splitlines()) == 1), err[-2000:]
    if code == 2:
        assert tree(sweep_folder) == before


def _run_tiny_schedule(path: Path, root: Path) -> dict:
    """The schedule file at ``path`` as loaded, run at a tiny budget: its first two operating
    points, one screened start, two IPOPT iterations, written under ``root``."""
    from swashlab.design.gaintable.table import ScheduledStudy, load_schedule, run_schedule

    scheduled = load_schedule(path)
    data = scheduled.study.to_dict()
    data["study"]["results"] = str(root / "out")
    data["optimizer"] = {**data["optimizer"], "quick_starts": 1, "max_iter": 2}
    s = scheduled.schedule
    data["schedule"] = {"variable": s.variable, "values": list(s.values[:2])}
    tiny = ScheduledStudy.from_dict(data, source=str(path), base_dir=root)
    record = run_schedule(tiny, quick=True)
    assert [r[s.variable] for r in record["rows"]] == list(s.values[:2])
    assert tiny.table_path.is_file() and tiny.table_path.is_relative_to(root)
    return record


@settings(SETTINGS, max_examples=6)
@given(text=mutated(SCHEDULE))
def test_mutated_schedule_runs_or_is_refused(capsys, text):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        path = root / "schedule.toml"
        path.write_text(text, encoding="utf-8")
        _refused_or(
            capsys, ["table", "run", str(path)], path, root, lambda: _run_tiny_schedule(path, root)
        )


def test_shipped_schedule_runs_at_the_tiny_budget(tmp_path):
    """The tiny run the property gives an accepted file works on the unmutated file."""
    shutil.copy(SCHEDULE, tmp_path / "schedule.toml")
    record = _run_tiny_schedule(tmp_path / "schedule.toml", tmp_path)
    assert all(r["status"] for r in record["rows"])
