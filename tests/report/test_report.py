"""The study report: every file written, figures valid, the claims derived from the data."""

import copy
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from swashlab.design import report
from swashlab.design.report import REPORT_FILES, thesis_claims, write_report
from swashlab.design.study.run import load_result, run_study
from swashlab.design.study.schema import Study, load_study

FIXED_TOML = """\
[study]
name = "fixed"
description = "The 2-mass FCA as built, no optimisation"
seed = 7

[model]
kind = "2mass"

[optimizer]
method = "none"

[[constraints]]
metric = "sine_flow_l_per_min"
max = "pump_share"

[[constraints]]
metric = "sine_spool_opening_m"
max = "valve_max_opening"

"""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BANDWIDTH = {"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}
PEAK = {"metric": "peak_db", "output": "x_R", "direction": "minimize"}


def _study(base: Path, name: str, method: str, objectives: list, *, compare: bool = False) -> Study:
    return Study.from_dict(
        {
            "study": {"name": name, "seed": 3, "description": f"{method} on the 2-mass model"},
            "model": {"kind": "2mass"},
            "structure": {"feedback_actuator": "servo"},
            "variables": [
                {"name": "K_ls", "low": 0.05, "high": 0.3},
                {"name": "f2_f1", "low": 0.0, "high": 1.0},
            ],
            "objectives": objectives,
            "constraints": [
                {"metric": "stable"},
                {"metric": "peak_db", "output": "x_R", "max": 12.0},
            ],
            "optimizer": {"method": method, "trials": 64, "batch_size": 32},
            "compare": {"thesis_strategies": compare},
        },
        base_dir=base,
    )


@pytest.fixture(scope="module")
def records(tmp_path_factory) -> dict[str, dict]:
    base = tmp_path_factory.mktemp("studies")
    (base / "fixed.toml").write_text(FIXED_TOML, encoding="utf-8")
    fixed = load_study(base / "fixed.toml")
    run_study(fixed)
    tpe = run_study(_study(base, "tpe", "optuna-tpe", [BANDWIDTH], compare=True))
    nsga = run_study(_study(base, "nsga", "optuna-nsga2", [BANDWIDTH, PEAK]))
    # a second front to share the Pareto axes (another structure's study, say), shifted
    other = copy.deepcopy(nsga)
    other["provenance"].update(study_name="nsga-b", seed=5)
    other["study"]["study"]["name"] = "nsga-b"
    for trial in other["optimizer_status"]["optuna"]["all_trials"]:
        trial["objectives"] = [v + 0.2 for v in trial["objectives"]]
    for point in other["optimizer_status"]["optuna"]["pareto"]:
        point["objectives"] = [v + 0.2 for v in point["objectives"]]
    return {
        "fixed": load_result(fixed.results_dir),  # from disk: "inf"/"nan" strings included
        "tpe": tpe,
        "nsga": nsga,
        "nsga-b": other,
        "sha": fixed.file_hash,
    }


@pytest.fixture(scope="module")
def written(records, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report"
    order = [records[k] for k in ("nsga", "nsga-b", "tpe", "fixed")]
    assert write_report(order, out) == out
    return out


def _claim(md: str, start: str) -> str:
    match = re.search(
        rf"^- \*\*{re.escape(start)}: (reproduced|not reproduced)\.\*\*", md, flags=re.M
    )
    assert match, f"no claim line {start!r}"
    return match[1]


def _md_tables(md: str) -> list[list[list[str]]]:
    tables, current = [], None
    for line in md.splitlines():
        if line.startswith("|"):
            if re.fullmatch(r"\|(---\|)+", line):
                continue
            cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
            row = [c.strip().replace("\\|", "|") for c in cells]
            if current is None:
                current = []
                tables.append(current)
            current.append(row)
        else:
            current = None
    return tables


class _Tables(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self.cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][-1].append("".join(self.cell).strip())
            self.cell = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)


def _png_ok(path: Path) -> None:
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000, path.name
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[0] > 300 and pixels.shape[1] > 300
    assert float(np.std(pixels[..., :3])) > 0.02  # not a blank canvas


def test_report_folder_has_every_file_and_valid_figures(written):
    names = {p.name for p in written.iterdir()}
    assert names == {*REPORT_FILES, "history.png", "pareto.png", "verification.png"}
    for png in ("bode.png", "history.png", "pareto.png", "verification.png"):
        _png_ok(written / png)
    assert not [p for p in written.parent.iterdir() if p.name.startswith(".")]  # no temp left
    summary = json.loads((written / "summary.json").read_text())
    assert summary["records"] == ["nsga", "nsga-b", "tpe", "fixed"]
    assert summary["pareto_records"] == ["nsga", "nsga-b"]  # both fronts on one plot
    assert summary["figures"] == ["bode.png", "history.png", "pareto.png", "verification.png"]
    kinds = [row["kind"] for row in summary["comparison"]]
    assert kinds[:4] == ["best"] * 4 and kinds[4] == "uncontrolled" and "strategy" in kinds


def test_markdown_has_provenance_sections_and_derived_claims(records, written):
    md = (written / "report.md").read_text()
    assert md.startswith("# swashlab study report: nsga\n")
    assert "optuna-nsga2 on the 2-mass model" in md
    assert records["sha"] and records["sha"] in md
    assert "| seed | 3 | 5 | 3 | 7 |" in md
    assert "| budget | full: 64 trials | full: 64 trials | full: 64 trials | full |" in md
    for section in (
        "## Provenance",
        "## Model and structure",
        "## Optimiser status",
        "## Best design",
        "## Key metrics",
        "### Frequency response",
        "## What the thesis claims and what this model says",
    ):
        assert section in md
    assert "![" in md and "(bode.png)" in md and "(pareto.png)" in md and "(history.png)" in md
    # the verdicts follow the strategy rows of the record (the tpe one: the first with them)
    rows = records["tpe"]["thesis_strategies"]
    base, others = rows[0], [r for r in rows[1:] if r["stable"]]
    assert _claim(md, "Rotor resonance lifted to about 6 Hz") == (
        "reproduced" if max(r["peak_hz"] for r in others) >= 5.4 else "not reproduced"
    )
    assert _claim(md, "A lower rotor peak than the uncontrolled FCA") == (
        "reproduced" if any(r["peak_db"] < base["peak_db"] for r in others) else "not reproduced"
    )
    assert _claim(md, "−3 dB range beyond 15 Hz") == (
        "reproduced" if max(r["upper_bandwidth_hz"] for r in others) > 15 else "not reproduced"
    )
    assert f"{max(r['peak_hz'] for r in others):.4g} Hz" in md
    unstable = [r for r in rows if not r["stable"]]
    assert f"**Unstable strategies: {len(unstable)}.**" in md
    dominated = sum(bool(r.get("dominated_by_best")) for r in rows)
    assert "**Best design of tpe**" in md and f"dominates {dominated} of the" in md
    summary = json.loads((written / "summary.json").read_text())
    assert summary["claims"]["verdicts"]["resonance_lifted"] is (
        _claim(md, "Rotor resonance lifted to about 6 Hz") == "reproduced"
    )
    assert summary["dominance"][0]["record"] == "tpe"


def test_html_has_the_same_tables_and_images(written):
    md = (written / "report.md").read_text()
    page = (written / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<style>" in page
    parser = _Tables()
    parser.feed(page)
    md_tables = _md_tables(md)
    assert len(md_tables) >= 10
    assert parser.tables == md_tables
    for png in ("bode.png", "history.png", "pareto.png"):
        assert f'<img src="{png}"' in page
    assert "What the thesis claims and what this model says</h2>" in page


def test_claims_flip_with_the_numbers_and_ipopt_failures_are_shown(records, tmp_path):
    fake = copy.deepcopy(records["tpe"])
    rows = fake["thesis_strategies"]
    stable = [r for r in rows[1:] if r["stable"]]
    stable[0]["peak_hz"] = 6.1
    stable[1]["upper_bandwidth_hz"] = 16.0
    for r in stable:
        r["peak_db"] = rows[0]["peak_db"] + 1.0
    fake["optimizer_status"]["ipopt"] = {
        "method": "ipopt",
        "build_seconds": 0.5,
        "starts": [
            {
                "status": "Solve_Succeeded",
                "success": True,
                "iterations": 12,
                "seconds": 0.1,
                "bandwidth_hz": 4.1,
                "reason": "",
            },
            {
                "status": "Infeasible_Problem_Detected",
                "success": False,
                "iterations": 80,
                "seconds": 0.4,
                "bandwidth_hz": "nan",
                "reason": "IPOPT found no feasible point",
            },
        ],
    }
    out = write_report([fake], tmp_path / "fake")
    md = (out / "report.md").read_text()
    assert _claim(md, "Rotor resonance lifted to about 6 Hz") == "reproduced"
    assert "is 6.1 Hz" in md
    assert _claim(md, "−3 dB range beyond 15 Hz") == "reproduced"
    assert _claim(md, "A lower rotor peak than the uncontrolled FCA") == "not reproduced"
    assert "IPOPT: 2 starts, 1 failed" in md
    assert "| 2 | Infeasible_Problem_Detected | no | 80 | 0.40 | n/a | IPOPT found no" in md
    verdicts = json.loads((out / "summary.json").read_text())["claims"]["verdicts"]
    assert verdicts == {"resonance_lifted": True, "lower_peak": False, "range_beyond_15hz": True}
    assert not (out / "pareto.png").exists()  # no multi-objective record


def test_strategy_metrics_from_the_record_equal_a_re_evaluation(records):
    """The report reads each thesis strategy's stored evaluation; without one (an older record)
    it re-evaluates, and both give the same metrics, exactly."""
    from swashlab.design.report.designs import thesis_strategy_entries
    from swashlab.design.report.reading import normalise

    stored = normalise(records["tpe"])
    rows = stored["thesis_strategies"]
    assert rows and all(r["evaluation"]["channels"] or not r["stable"] for r in rows)
    older = copy.deepcopy(stored)
    for row in older["thesis_strategies"]:
        del row["evaluation"]
    got, want = thesis_strategy_entries(stored), thesis_strategy_entries(older)
    assert [e.label for e in got] == [e.label for e in want] and len(got) == len(rows)
    for a, b in zip(got, want, strict=True):
        assert json.dumps(a.metrics) == json.dumps(b.metrics), a.label
        assert a.metrics["step.flow_l_per_min"] is not None or not a.metrics["stable"], a.label


def test_thesis_claims_unit():
    def row(name, sca, ratio, stable=True, hz=2.4, db=10.0, upper=4.0):
        values = (hz, db, upper) if stable else (None, None, None)
        return {
            "strategy": name,
            "sca": sca,
            "f2_f1": ratio,
            "stable": stable,
            "peak_hz": values[0],
            "peak_db": values[1],
            "upper_bandwidth_hz": values[2],
            "bandwidth_hz": values[2],
            "within_physical_limits": stable,
        }

    rows = [
        row("no control", "none", 0.0),
        row("s1", "none", 0.33, hz=5.5, db=12.0),
        row("s2", "none", 1.0, stable=False),
        row("s3", "P", 3.0, hz="inf", upper=16.0),
    ]
    c = thesis_claims(rows)
    assert c["verdicts"] == {
        "resonance_lifted": True,
        "lower_peak": False,
        "range_beyond_15hz": True,
    }
    assert c["highest_peak"]["strategy"] == "s1"  # "inf" is not a peak frequency
    assert c["unstable"] == ["s2, f2/f1 = 1, SCA none"]
    assert thesis_claims([row("no control", "none", 0.0)])["verdicts"] == {
        "resonance_lifted": None,
        "lower_peak": None,
        "range_beyond_15hz": None,
    }


def test_failure_leaves_no_report_and_no_temp_folder(records, written, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("plotting failed")

    monkeypatch.setattr(report.writer, "history_figure", boom)  # after bode.png is written
    out = tmp_path / "new" / "report"
    with pytest.raises(RuntimeError, match="plotting failed"):
        write_report([records["tpe"]], out)
    assert list(out.parent.iterdir()) == []
    # an earlier report at ``out`` stays as it was
    old = tmp_path / "old" / "report"
    shutil.copytree(written, old)
    before = {p.name: p.read_bytes() for p in old.iterdir()}
    with pytest.raises(RuntimeError):
        write_report([records["tpe"]], old)
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before
    assert [p.name for p in old.parent.iterdir()] == ["report"]


def test_the_verification_in_a_forked_child_gives_the_report_of_one_process(
    records, tmp_path, monkeypatch
):
    """The nonlinear verification (and its figure) runs in a forked child while the rest is
    drawn; the files are the ones a single process writes, byte for byte (the time masked)."""
    from swashlab.design import forking

    order = [records["tpe"]]
    forks = []
    fork = forking.Pending._fork
    monkeypatch.setattr(forking.Pending, "_fork", lambda self: forks.append(1) or fork(self))
    monkeypatch.setenv(forking.FORK_ENV, "1")  # forced, whatever the load
    forked = write_report(order, tmp_path / "forked")
    assert forks == ([1] if forking.can_fork() else [])
    monkeypatch.setenv(forking.FORK_ENV, "0")
    serial = write_report(order, tmp_path / "serial")
    assert len(forks) <= 1
    stamp = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")
    names = sorted(p.name for p in serial.iterdir())
    assert "verification.png" in names and names == sorted(p.name for p in forked.iterdir())
    for name in names:
        a, b = ((folder / name).read_bytes() for folder in (forked, serial))
        if name.endswith((".md", ".html", ".json")):
            a, b = (stamp.sub("T", x.decode()) for x in (a, b))
        assert a == b, name


def test_refuses_to_replace_a_folder_that_is_not_a_report(records, tmp_path):
    keep = tmp_path / "data"
    keep.mkdir()
    (keep / "measurements.csv").write_text("1,2\n")
    with pytest.raises(FileExistsError):
        write_report([records["fixed"]], keep)
    assert (keep / "measurements.csv").exists()
    with pytest.raises(ValueError):
        write_report([], tmp_path / "empty")
