"""The 17 findings of issue 15, each refused cleanly (each test failed before the fix)."""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import pytest
from fuzzkit import STUDY, refused

from swashlab.design.cli import main
from swashlab.design.limits import MAX_MESSAGE_CHARS
from swashlab.design.study.schema import load_study
from swashlab.models.errors import FileError


def _study(tmp_path: Path, old: str, new: str) -> Path:
    text = STUDY.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "study.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("trials = 3000", "trials = 1000000000000000", "optimizer.trials"),
        ("trials = 3000", f"trials = {2**70}", "optimizer.trials"),
        ("trials = 3000", "trials = 1000000000000", "optimizer.trials"),
        ("batch_size = 64", "batch_size = 1000000000000", "optimizer.batch_size"),
    ],
)
def test_unbounded_budgets_are_refused_with_the_limit(tmp_path, old, new, field):
    path = _study(tmp_path, old, new)
    with pytest.raises(FileError, match=rf"{re.escape(field)}: at most \d"):
        load_study(path)


def test_budget_refused_by_the_cli_before_anything_is_written(tmp_path, capsys):
    path = _study(tmp_path, "trials = 3000", "trials = 1000000000000000")
    refused(capsys, ["study", "run", str(path)], (str(path), "optimizer.trials"), tmp_path)


def test_kinematics_checks_the_stroke(tmp_path, capsys):
    line = refused(capsys, ["kinematics", "--col", "10"], "--col", tmp_path)
    assert "0.04" in line


def _table(table_dir: Path, tmp_path: Path, change) -> Path:
    data = json.loads((table_dir / "table.json").read_text(encoding="utf-8"))
    data = change(data)
    path = tmp_path / "t.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def test_table_of_another_format_version_is_refused(table_dir, tmp_path, capsys):
    path = _table(table_dir, tmp_path, lambda d: {**d, "format_version": 99})
    refused(capsys, ["import", str(path)], (str(path), "format_version"), tmp_path)


def test_empty_table_is_refused(table_dir, tmp_path, capsys):
    path = _table(table_dir, tmp_path, lambda d: {**d, "rows": []})
    refused(capsys, ["import", str(path)], (str(path), "rows"), tmp_path)


def test_json_array_table_names_the_file(table_dir, tmp_path, capsys):
    path = _table(table_dir, tmp_path, lambda d: [d])
    refused(capsys, ["import", str(path)], str(path), tmp_path)


def test_export_checks_out_before_any_work(table_dir, tmp_path, capsys):
    out = "/proc/nope/x.csv"
    refused(capsys, ["export", str(table_dir / "table.json"), "--out", out], "--out", tmp_path)


def _warm(tmp_path: Path) -> None:
    """Import the command's modules (a fixed cost of any run, not of refusing a file)."""
    assert main(["study", "run", str(tmp_path / "missing.toml")]) == 2


def test_deeply_nested_toml_is_refused_quickly(tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n", encoding="utf-8")
    _warm(tmp_path)
    start = time.perf_counter()
    refused(capsys, ["study", "run", str(path)], str(path), tmp_path)
    assert time.perf_counter() - start < 5.0


def test_misspelt_key_is_unknown_with_did_you_mean(tmp_path):
    path = _study(tmp_path, "high = 0.6", "hihg = 0.6")
    with pytest.raises(FileError) as info:
        load_study(path)
    message = str(info.value)
    assert "variables[0]." in message
    assert "unknown key 'hihg'" in message and "did you mean 'high'" in message


def test_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "study.toml"
    path.write_bytes(b"\xef\xbb\xbf" + STUDY.read_bytes())
    assert load_study(path).to_dict() == load_study(STUDY).to_dict()


def test_random_bytes_mat_names_the_file(tmp_path, capsys):
    path = tmp_path / "t.mat"
    path.write_bytes(bytes(range(256)) * 8)
    refused(capsys, ["import", str(path)], str(path), tmp_path)


def test_negative_mass_in_a_table_names_file_and_parameter(table_dir, tmp_path, capsys):
    def change(d):
        d["parameters"]["blade_mass"] = -1.0
        return d

    path = _table(table_dir, tmp_path, change)
    refused(capsys, ["import", str(path)], (str(path), "blade_mass"), tmp_path)


def test_huge_gains_give_a_bounded_message(table_dir, tmp_path, capsys):
    def change(d):
        for row in d["rows"]:
            for key in ("K_P", "K_I"):
                if key in row:
                    row[key] = 1e308
        for key in ("K_P", "K_I"):
            if key in d.get("controller", {}):
                d["controller"][key] = 1e308
        return d

    path = _table(table_dir, tmp_path, change)
    line = refused(capsys, ["import", str(path)], str(path), tmp_path)
    assert len(line) <= MAX_MESSAGE_CHARS


def test_huge_study_file_is_refused_quickly(tmp_path, capsys):
    path = tmp_path / "big.toml"
    with path.open("wb") as handle:
        handle.write(STUDY.read_bytes())
        handle.write(b"# padding padding padding padding padding padding padding\n" * 900_000)
    assert path.stat().st_size > 50_000_000
    _warm(tmp_path)
    start = time.perf_counter()
    refused(capsys, ["study", "run", str(path)], str(path), tmp_path)
    assert time.perf_counter() - start < 5.0


def test_interrupted_report_temporaries_are_removed(table_dir, capsys):
    results = table_dir / "study"
    leftover = results / ".report.abc123.tmp"
    leftover.mkdir()
    (leftover / "bode.png").write_bytes(b"partial")
    old = results / ".report.def456.old"
    old.mkdir()
    capsys.readouterr()
    assert main(["study", "report", str(results)]) == 0, capsys.readouterr().err
    assert not leftover.exists() and not old.exists()
    assert (results / "report" / "report.md").exists()
    assert not [p for p in os.listdir(results) if p.endswith((".tmp", ".old"))]
