"""Gain tables: a scheduled study run, exported (CSV/JSON/MAT), imported and re-evaluated."""

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from swashlab.design.gaintable import table as gain_table
from swashlab.design.gaintable.table import (
    REPRODUCE_RTOL,
    ScheduledStudy,
    export_table,
    interpolate,
    load_schedule,
    load_table,
    reevaluate,
)
from swashlab.design.study.run import StudyContext, run_study
from swashlab.design.study.schema import Study, StudyError, load_study

STUDIES = Path(__file__).resolve().parents[2] / "studies"
SHIPPED = STUDIES / "gain-schedule.toml"
SWASHLAB = Path(sys.executable).parent / "swashlab"
GRID = [1.0e9, 1.3e9, 1.6e9]


def cli(*args: str) -> subprocess.CompletedProcess:
    assert SWASHLAB.exists(), "the swashlab console script is not installed"
    return subprocess.run([str(SWASHLAB), *args], capture_output=True, text=True, timeout=300)


def small_schedule(folder: Path, text: str | None = None) -> Path:
    """The shipped schedule on 3 points, one IPOPT start, results in ``folder``/out."""
    text = SHIPPED.read_text(encoding="utf-8") if text is None else text
    lines = []
    for line in text.splitlines():
        if line.startswith("values = "):
            line = f"values = {GRID!r}"
        elif line.startswith("starts = "):
            line = "starts = 1"
        lines.append(line)
        if line.startswith("seed = "):
            lines.append('results = "out"')
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "schedule.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def scheduled(tmp_path_factory):
    """Run through the CLI once: (study file, record as printed, record as loaded back)."""
    path = small_schedule(tmp_path_factory.mktemp("schedule"))
    proc = cli("table", "run", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    table_file = path.parent / "out" / "gain-table.json"
    assert table_file.exists()
    return path, json.loads(proc.stdout), load_table(table_file)


def test_shipped_schedule_is_valid():
    s = load_schedule(SHIPPED)
    assert s.schedule.variable == "bulk_modulus" and len(s.schedule.values) >= 4
    assert s.study.optimizer.method == "ipopt"
    extended = load_study(STUDIES / "max-bandwidth-extended.toml")
    assert s.study.variables == extended.variables
    assert s.study.constraints == extended.constraints
    assert s.study.structure() == extended.structure()


def test_one_row_per_point_with_units_and_status(scheduled):
    _, printed, table = scheduled
    rows = table["rows"]
    assert [r["bulk_modulus"] for r in rows] == GRID
    assert table["schedule"]["variable"] == "bulk_modulus" and table["schedule"]["unit"] == "Pa"
    for name in ("K_ls", "K_P", "K_I", "f2_f1", "K_vR", "K_pL"):
        assert name in table["columns"]
    expected = {
        "x_R_bandwidth_hz": "Hz",
        "x_p_bandwidth_hz": "Hz",
        "x_R_peak_db": "dB",
        "x_R_peak_hz": "Hz",
        "phase_margin_deg": "deg",
        "sine_flow_l_per_min": "L/min",
        "sine_spool_opening_m": "m",
        "sine_piston_travel_m": "m",
        "margin_peak_db_x_R": "dB",
        "margin_sine_flow_l_per_min": "L/min",
        "K_P": "m/m",
        "K_I": "1/s",
        "bulk_modulus": "Pa",
    }
    assert {k: table["units"][k] for k in expected} == expected
    assert set(table["units"]) == set(table["columns"])
    margins = [c for c in table["columns"] if c.startswith("margin_")]
    assert len(margins) == 6  # one per constraint
    for row, status in zip(rows, printed["optimizer_status"], strict=True):
        assert set(row) == set(table["columns"])
        assert row["feasible"], row
        assert row["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), status
        assert row["x_R_peak_db"] <= 1.0 + 1e-9
        # margins are value - limit signed so >= 0 holds (within the check's 1e-6 tolerance)
        assert all(row[m] >= -2e-5 for m in margins), row  # 1e-6 of the ~20 L/min limit
        assert row["margin_peak_db_x_R"] == pytest.approx(1.0 - row["x_R_peak_db"])
    # later points start from the previous optimum
    assert [s["starts"][0]["kind"] for s in printed["optimizer_status"]] == [
        "screened",
        "warm",
        "warm",
    ]
    assert printed["rows"] == json.loads(json.dumps(printed["rows"]))


def test_rows_rebuild_the_optimisers_design(scheduled):
    path, _, table = scheduled
    s = load_schedule(path)
    row = table["rows"][1]
    values = [row[v["column"]] for v in table["variables"]]
    ctx = StudyContext(s.point(row["bulk_modulus"]))
    assert gain_table._design_at(table, row["bulk_modulus"], values) == ctx.design(values)


def test_record_carries_provenance(scheduled):
    path, printed, table = scheduled
    p = table["provenance"]
    assert p["swashlab_version"]
    assert p["study_file_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert p["seed"] == 20261213
    assert p["created"].startswith("20")
    assert p["optimizer_status"] == [r["status"] for r in table["rows"]]
    assert table["parameters"]["bulk_modulus"] == 1.379e9  # the base set, unscheduled
    assert printed["provenance"] == table["provenance"]


@pytest.mark.parametrize("fmt", ["csv", "json", "mat"])
def test_export_import_reproduces_the_metrics(scheduled, tmp_path, fmt):
    path, _, table = scheduled
    out = export_table(path.parent / "out", fmt, tmp_path / f"t.{fmt}")
    back = load_table(out)
    assert back["rows"] == table["rows"]  # full precision, every column
    assert back["units"] == table["units"]
    assert back["parameters"] == table["parameters"]
    report = reevaluate(back)
    assert report["reproduced"] and report["max_relative_difference"] <= REPRODUCE_RTOL
    assert [r["feasible"] for r in report["rows"]] == [r["feasible"] for r in table["rows"]]


def test_exports_carry_provenance_and_units(scheduled, tmp_path):
    path, _, table = scheduled
    folder = path.parent / "out"
    sha = hashlib.sha256(path.read_bytes()).hexdigest()

    text = export_table(folder, "csv", tmp_path / "t.csv").read_text(encoding="utf-8")
    header = dict(
        line[2:].split(": ", 1)
        for line in text.splitlines()
        if line.startswith("# ") and ": " in line
    )
    assert json.loads(header["provenance.study_file_sha256"]) == sha
    assert json.loads(header["provenance.seed"]) == 20261213
    for key in ("swashlab_version", "created", "optimizer_status"):
        assert json.loads(header[f"provenance.{key}"]), key
    assert json.loads(header["schedule.variable"]) == "bulk_modulus"
    body = [line for line in text.splitlines() if not line.startswith("#")]
    assert body[0].split(",") == table["columns"]
    assert body[1].split(",") == [table["units"][c] for c in table["columns"]]
    assert len(body) == 2 + len(GRID)

    mat = scipy.io.loadmat(export_table(folder, "mat", tmp_path / "t.mat"), simplify_cells=True)
    assert mat["provenance"]["study_file_sha256"] == sha
    assert mat["provenance"]["seed"] == 20261213
    assert mat["units"]["x_R_bandwidth_hz"] == "Hz"
    assert np.array_equal(mat["gain_table"]["bulk_modulus"], GRID)
    assert mat["gain_table"]["K_ls"].dtype == np.float64
    assert list(mat["gain_table"]["status"]) == [r["status"] for r in table["rows"]]
    assert mat["schedule"]["variable"] == "bulk_modulus"

    data = json.loads(export_table(folder, "json", tmp_path / "t.json").read_text())
    assert data["provenance"]["study_file_sha256"] == sha
    assert data["units"] == table["units"]


def test_cli_export_and_import(scheduled, tmp_path):
    path, _, _ = scheduled
    out = tmp_path / "table.mat"
    proc = cli("export", str(path.parent / "out"), "--format", "mat", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    proc = cli("import", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["reproduced"] and len(report["rows"]) == len(GRID)
    default = cli("export", str(path.parent / "out" / "gain-table.json"), "--format", "csv")
    assert default.returncode == 0 and (path.parent / "out" / "gain-table.csv").exists()
    # `evaluate --table` is the same re-evaluation
    same = cli("evaluate", "--table", str(out), "--json")
    assert same.returncode == 0, same.stderr
    again = json.loads(same.stdout)
    assert again["reproduced"] and again["rows"] == report["rows"]
    both = cli("evaluate", "3mass", "--table", str(out))
    assert both.returncode == 2 and "drop KIND" in both.stderr


def test_interpolated_midpoint_is_evaluated(scheduled, tmp_path):
    path, _, table = scheduled
    lo, hi = table["rows"][0], table["rows"][1]
    at = 0.5 * (GRID[0] + GRID[1])
    report = interpolate(table, at)
    assert report["between"] == GRID[:2] and report["weight"] == pytest.approx(0.5)
    for v in table["variables"]:
        c = v["column"]
        assert report["design"][c] == pytest.approx(0.5 * (lo[c] + hi[c]), rel=1e-12)
    assert isinstance(report["stable"], bool)
    assert [c["constraint"] for c in report["constraints"]] == [
        c["constraint"] for c in table["constraints"]
    ]
    assert all(isinstance(c["satisfied"], bool) for c in report["constraints"])
    assert report["feasible"] == all(c["satisfied"] for c in report["constraints"])
    # at a grid point the interpolant is that row's design
    exact = interpolate(table, GRID[1])
    assert exact["metrics"]["x_R_bandwidth_hz"] == table["rows"][1]["x_R_bandwidth_hz"]

    csv_file = export_table(path.parent / "out", "csv", tmp_path / "t.csv")
    proc = cli("evaluate-table", str(csv_file), "--at", repr(at))
    assert proc.returncode == 0, proc.stderr
    assert "stable" in proc.stdout.lower() and "phase_margin_deg" in proc.stdout
    outside = cli("import", str(csv_file), "--at", "2e9")
    assert outside.returncode == 2 and "outside" in outside.stderr
    assert len(outside.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("fmt", ["csv", "mat", "json"])
def test_writes_are_atomic(scheduled, tmp_path, monkeypatch, fmt):
    _, _, table = scheduled

    def failing(data, handle):
        handle.write(b"half a table")
        raise OSError("disk full")

    def failing_savemat(handle, *args, **kwargs):
        handle.write(b"MATLAB 5.0 half")
        raise OSError("disk full")

    if fmt == "mat":
        monkeypatch.setattr(gain_table, "savemat", failing_savemat)
    else:
        monkeypatch.setitem(gain_table._WRITERS, fmt, failing)
    existing = tmp_path / f"existing.{fmt}"
    existing.write_bytes(b"the previous export")
    with pytest.raises(OSError, match="disk full"):
        gain_table.write_table(existing, table, fmt)
    assert existing.read_bytes() == b"the previous export"
    absent = tmp_path / f"absent.{fmt}"
    with pytest.raises(OSError, match="disk full"):
        gain_table.write_table(absent, table, fmt)
    assert not absent.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"existing.{fmt}"]


def test_study_result_exports_as_one_row(tmp_path):
    data = load_study(STUDIES / "max-bandwidth.toml").to_dict()
    data["study"]["results"] = str(tmp_path / "study")
    data["optimizer"] = {"method": "none"}
    data.pop("compare", None)
    record = run_study(Study.from_dict(data))
    out = export_table(tmp_path / "study", "csv")
    assert out.name == "best-design.csv"
    table = load_table(out)
    (row,) = table["rows"]
    assert table["schedule"] is None
    channel = record["best"]["evaluation"]["channels"]["x_R"]
    assert row["x_R_bandwidth_hz"] == channel["bandwidth_hz"]
    assert row["x_R_peak_db"] == channel["peak_db"]
    assert row["feasible"] == record["best"]["feasible"]
    assert reevaluate(table)["reproduced"]
    with pytest.raises(ValueError, match="not scheduled"):
        interpolate(table, 1.0)


BAD = [
    ('variable = "bulk_modulus"', 'variable = "bulk_modulos"', "schedule.variable", "unknown"),
    (f"values = {GRID!r}", "values = [1.3e9, 1.2e9]", "schedule.values[1]", "increasing"),
    (f"values = {GRID!r}", "values = [-1.0e9, 1.0e9]", "schedule.values[0]", "must be > 0"),
    ('label = "', 'lable = "', "schedule.lable", "unknown key"),
    (
        'variable = "bulk_modulus"',
        'variable = "tank_pressure"',
        "schedule.values[0]",
        "must exceed",
    ),
    (f"values = {GRID!r}", "values = [1.0e9]", "schedule.values", "at least 2"),
    (f"values = {GRID!r}", 'values = [1.0e9, "2e9"]', "schedule.values[1]", "a finite number"),
]


@pytest.mark.parametrize(("old", "new", "field", "problem"), BAD, ids=[b[2] + b[3] for b in BAD])
def test_bad_schedule_is_one_line_exit_2_nothing_written(tmp_path, old, new, field, problem):
    path = small_schedule(tmp_path)
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new), encoding="utf-8")
    with pytest.raises(StudyError) as info:
        load_schedule(path)
    assert info.value.field == field and problem in info.value.problem
    proc = cli("table", "run", str(path))
    assert proc.returncode == 2
    assert proc.stdout == ""
    (line,) = proc.stderr.strip().splitlines()
    assert str(path) in line and f"{field}:" in line and problem in line
    assert not (tmp_path / "out").exists()


def test_schedule_must_not_fight_the_study():
    data = load_study(STUDIES / "max-bandwidth-extended.toml").to_dict()
    data["schedule"] = {"variable": "layshaft_ratio", "values": [0.1, 0.2]}
    with pytest.raises(StudyError, match=r"schedule.variable: layshaft_ratio is a design var"):
        ScheduledStudy.from_dict(data)
    data["schedule"] = {"variable": "bulk_modulus", "values": [1e9, 2e9]}
    data["model"]["parameters"] = {"bulk_modulus": 1.2e9}
    with pytest.raises(StudyError, match="also set in"):
        ScheduledStudy.from_dict(data)
    data["model"]["parameters"] = {}
    data["objectives"][0]["direction"] = "minimize"
    with pytest.raises(StudyError, match=r"objectives: .*maximises"):
        ScheduledStudy.from_dict(data)


def test_tampered_table_is_not_reproduced(scheduled, tmp_path):
    path, _, _ = scheduled
    out = export_table(path.parent / "out", "csv", tmp_path / "t.csv")
    lines = out.read_text(encoding="utf-8").splitlines()
    columns = next(line for line in lines if not line.startswith("#")).split(",")
    i = columns.index("x_R_bandwidth_hz")
    cells = lines[-1].split(",")
    cells[i] = repr(float(cells[i]) * (1 + 1e-6))
    lines[-1] = ",".join(cells)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    report = reevaluate(load_table(out))
    assert not report["reproduced"]
    assert report["rows"][-1]["worst_column"] == "x_R_bandwidth_hz"
    assert math.isclose(report["max_relative_difference"], 1e-6, rel_tol=1e-3)
    assert cli("import", str(out)).returncode == 1


def test_an_interrupted_run_resumes_at_the_next_point(scheduled, tmp_path):
    # Interrupted after the first operating point (Ctrl-C in the progress callback), the run
    # leaves that row in gain-table.partial.json; running again solves only the other points
    # and gives the uninterrupted table (the fixture's, same file and seed).
    _, printed, _ = scheduled
    path = small_schedule(tmp_path)
    partial = path.parent / "out" / gain_table.PARTIAL_FILE

    def stop_after_first(done, total, row):
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        gain_table.run_schedule(path, progress=stop_after_first)
    assert not (path.parent / "out" / "gain-table.json").exists()
    assert len(json.loads(partial.read_text())["rows"]) == 1

    solved = []
    record = gain_table.run_schedule(path, progress=lambda d, t, row: solved.append(d))
    assert record["resumed_points"] == 1 and solved == [2, 3]
    assert not partial.exists()
    for got, want in zip(record["rows"], printed["rows"], strict=True):
        assert got.keys() == want.keys()
        for key, value in want.items():
            if isinstance(value, float):
                assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
            else:
                assert got[key] == value, key

    # a partial file of another plan is not resumed
    partial.write_text(json.dumps({"plan": {"formulation": "0"}, "rows": [{"x": 1}]}))
    assert gain_table.resumed_rows(partial, {"plan": {"formulation": "2"}}) == ([], [])
