"""Reports that open with the answer (issue 14, finding 4), and ``study show`` of a front.

The first section is the best design: its objective, its constraints against their limits, its
verdict against the thesis strategies and its variables with those at a bound flagged; the
evidence follows. Every figure gives a record one colour, the best design's Bode line is the
widest; the Pareto plot's points are not joined, its strategy labels do not overlap, a third
objective is the points' colour, and a quick or dominated front carries a caveat.
"""

import copy
import itertools
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from swashlab.design.report import figures, write_report
from swashlab.design.report.designs import thesis_strategy_entries
from swashlab.design.report.sections import at_bound
from swashlab.design.study.run import run_study
from swashlab.design.study.schema import Study

SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent)) or shutil.which(
    "swashlab"
)
BANDWIDTH = {"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}
PEAK = {"metric": "peak_db", "output": "x_R", "direction": "minimize"}
PM = {"metric": "phase_margin_deg", "output": "x_R", "direction": "maximize"}


def _study(base: Path, name: str, method: str, objectives: list, **extra) -> Study:
    data = {
        "study": {"name": name, "seed": 3, "results": str(base / name)},
        "model": {"kind": "2mass"},
        "structure": {"feedback_actuator": "servo"},
        "variables": [
            {"name": "K_ls", "low": 0.01, "high": 0.6, "log": True, "start": 0.593},
            {"name": "f2_f1", "low": 0.0, "high": 3.0, "start": 0.0},
        ],
        "objectives": objectives,
        "constraints": [{"metric": "stable"}, {"metric": "peak_db", "output": "x_R", "max": 12.0}],
        "optimizer": {"method": method, "trials": 64, "batch_size": 32},
        "compare": {"thesis_strategies": True},
    }
    data.update(extra)
    return Study.from_dict(data)


@pytest.fixture(scope="module")
def records(tmp_path_factory) -> dict[str, dict]:
    base = tmp_path_factory.mktemp("answer")
    return {
        "fixed": run_study(_study(base, "fixed", "none", [BANDWIDTH])),
        "tpe": run_study(_study(base, "tpe", "optuna-tpe", [BANDWIDTH])),
        "nsga": run_study(_study(base, "nsga", "optuna-nsga2", [BANDWIDTH, PEAK]), quick=True),
    }


def test_at_bound_flags_within_one_percent_of_the_range():
    # issue 14: K_ls 0.593 against 0.6 (log range 0.01 … 0.6) is at its bound; 0.5 is not
    assert at_bound(0.593, 0.01, 0.6, log=True) == "at upper bound"
    assert at_bound(0.6, 0.01, 0.6, log=True) == "at upper bound"
    assert at_bound(0.5, 0.01, 0.6, log=True) == ""  # 4.5 % of the log range below the top
    assert at_bound(0.0102, 0.01, 0.6, log=True) == "at lower bound"
    assert at_bound(2.975, 0.0, 3.0) == "at upper bound" and at_bound(2.9, 0.0, 3.0) == ""
    assert at_bound(0.02, 0.0, 3.0) == "at lower bound" and at_bound(None, 0.0, 1.0) == ""


def test_the_report_opens_with_the_best_design_and_flags_variables_at_bounds(records, tmp_path):
    out = write_report([records["fixed"], records["tpe"]], tmp_path / "report")
    md = (out / "report.md").read_text()
    sections = re.findall(r"^## (.+)$", md, flags=re.M)
    assert sections[0] == "Best design", sections
    assert sections.index("Provenance") > 0 and sections.index("Optimiser status") > 0
    answer = md.split("## Best design", 1)[1].split("\n## ", 1)[0]
    fixed = answer.split("### fixed", 1)[1].split("### tpe", 1)[0]
    best = records["fixed"]["best"]
    bandwidth = best["objectives"]["bandwidth_hz(x_R)"]
    assert f"**bandwidth_hz(x_R) {bandwidth:.4g} Hz** — " in fixed
    # K_ls = 0.593 of 0.01 … 0.6 (log): flagged in its row and in the sentence below the table
    row = next(line for line in fixed.splitlines() if line.startswith("| K_ls"))
    assert row.split("|")[5].strip() == "at upper bound"
    f2 = next(line for line in fixed.splitlines() if line.startswith("| f2_f1"))
    assert f2.split("|")[5].strip() == "at lower bound"
    assert (
        "**At a bound:** K_ls (layshaft_ratio) 0.593 (at upper bound), f2_f1 0 (at lower bound)"
    ) in fixed
    assert "Within 1% of the range" in fixed
    assert best["feasible"] and "— feasible (every constraint holds)." in fixed
    # every constraint against its limit, in the first section
    assert "| peak_db(x_R) |" in fixed and "≤ 12" in fixed
    # the verdict against the thesis strategies, from the record's own dominance flags
    tpe = answer.split("### tpe", 1)[1]
    rows = records["tpe"]["thesis_strategies"]
    stable = [r for r in rows if r["stable"]]
    dominated = sum(bool(r.get("dominated_by_best")) for r in stable)
    assert f"it dominates {dominated} of {len(stable)} stable strategies" in tpe
    for r in stable:
        if not r.get("dominated_by_best"):
            assert r["strategy"] in tpe.split("not dominated:", 1)[1]
    flags = [
        at_bound(v, lo, hi, log)
        for v, (lo, hi, log) in zip(
            records["tpe"]["best"]["variables"].values(),
            [(0.01, 0.6, True), (0.0, 3.0, False)],
            strict=True,
        )
    ]
    assert ("**At a bound:**" in tpe) == any(flags)
    # the evidence comes after the answer: provenance is not in the first section
    assert "sha256" not in answer


def _captured(monkeypatch, module) -> list:
    """The figures ``module`` saves, kept open so their matplotlib objects can be read."""
    kept = []
    real = module.save_figure_atomic

    def keep(fig, path, **kwargs):
        fig.canvas.draw()
        kept.append(fig)
        return real(fig, path, **kwargs)

    monkeypatch.setattr(module, "save_figure_atomic", keep)
    return kept


def test_pareto_points_are_not_joined_and_strategy_labels_do_not_overlap(
    records, tmp_path, monkeypatch
):
    kept = _captured(monkeypatch, figures)
    nsga = records["nsga"]
    strategies = thesis_strategy_entries(records["tpe"])
    plotted, skipped, caveats = figures.pareto_figure(
        [nsga], strategies, tmp_path / "pareto.png", figures.family_colours([nsga])
    )
    assert plotted == ["nsga"] and skipped == [] and (tmp_path / "pareto.png").exists()
    (fig,) = kept
    ax = fig.axes[0]
    joined = [line for line in ax.lines if len(line.get_xdata()) > 1]
    assert joined == []  # no front drawn as a line
    labels = [t for t in ax.texts if t.get_text().startswith("SCA ")]
    assert len(labels) == sum(bool(e.metrics.get("stable")) for e in strategies)
    canvas = FigureCanvasAgg(fig)  # the saved figure, drawn again
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = [Text.get_window_extent(t, renderer) for t in labels]  # the text, not its leader
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b)
    # a quick budget is a caveat, in the figure's title too
    assert any("quick budget" in c for c in caveats)
    assert "Caveat:" in ax.get_title()


def test_a_third_objective_is_the_fronts_colour_and_a_dominated_front_is_a_caveat(
    records, tmp_path, monkeypatch
):
    kept = _captured(monkeypatch, figures)
    three = copy.deepcopy(records["nsga"])
    three["study"]["objectives"].append(PM)
    third = [40.0 + 5.0 * i for i in range(len(three["optimizer_status"]["optuna"]["pareto"]))]
    for p, v in zip(three["optimizer_status"]["optuna"]["pareto"], third, strict=True):
        p["objectives"].append(v)
    worse = copy.deepcopy(records["nsga"])  # every point lower bandwidth and higher peak
    worse["provenance"].update(study_name="worse", quick=False)
    worse["study"]["study"]["name"] = "worse"
    for p in worse["optimizer_status"]["optuna"]["pareto"]:
        p["objectives"] = [p["objectives"][0] - 0.5, p["objectives"][1] + 0.5]
    _, _, caveats = figures.pareto_figure([three, worse], [], tmp_path / "p.png")
    (fig,) = kept
    assert len(fig.axes) == 2  # the axes and the third objective's colour bar
    assert fig.axes[1].get_xlabel().startswith("phase_margin_deg(x_R) [deg]")
    coloured = [c for c in fig.axes[0].collections if c.get_array() is not None]
    assert len(coloured) == 1 and np.allclose(coloured[0].get_array(), third)
    assert "every point of worse's front is dominated by nsga's" in caveats
    assert not any("worse ran at its quick budget" in c for c in caveats)


def test_one_colour_per_record_in_every_figure_and_the_best_line_widest(
    records, tmp_path, monkeypatch
):
    from swashlab.design.report import bode

    kept = _captured(monkeypatch, bode)
    write_report([records["tpe"], records["fixed"]], tmp_path / "r")
    (fig,) = kept
    colours = figures.family_colours([records["tpe"], records["fixed"]])
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    tpe, fixed = lines["best: tpe"], lines["best: fixed"]
    assert tpe.get_color() == colours["tpe"] and fixed.get_color() == colours["fixed"]
    assert tpe.get_linewidth() == figures.BEST_WIDTH
    others = [line for name, line in lines.items() if name != "best: tpe" and name[:1] != "_"]
    assert all(line.get_linewidth() < figures.BEST_WIDTH for line in others)
    # the same record, the same colour, in the next report too
    assert figures.family_colours([records["tpe"]])["tpe"] == colours["tpe"]


def test_study_show_of_a_front_lists_it_and_names_the_rule(records, tmp_path):
    folder = tmp_path / "nsga"
    folder.mkdir()
    (folder / "result.json").write_text(json.dumps(records["nsga"]), encoding="utf-8")
    proc = subprocess.run(
        [SWASHLAB, "study", "show", str(folder)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    front = records["nsga"]["optimizer_status"]["optuna"]["pareto"]
    feasible = [p for p in front if p["feasible"]]
    assert f"Pareto front ({len(front)} points" in proc.stdout
    rows = [line for line in proc.stdout.splitlines() if re.match(r"^\d+\s", line)]
    assert len(rows) == len(front)
    for line, point in zip(rows, front, strict=True):
        assert float(line.split()[1]) == pytest.approx(point["objectives"][0], rel=1e-5)
    looked = min(len(feasible), 8)
    assert (
        f"chosen by: the highest bandwidth_hz(x_R) (the first objective) among the first {looked}"
        f" of the front's {len(feasible)} feasible points"
    ) in proc.stdout
