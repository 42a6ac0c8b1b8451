"""Parameter-range sweeps: file validation, samplers, engines against the exact path, outputs."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.optimize import minimize_scalar

from swashlab.design.analysis import metrics
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.cli import main
from swashlab.design.progress import Progress
from swashlab.design.robustness.sweep import (
    SAMPLERS,
    Sweep,
    SweepEvaluator,
    load_sweep,
    run_sweep,
    sample_unit,
)

SWASHLAB = shutil.which("swashlab", path=str(Path(sys.executable).parent)) or shutil.which(
    "swashlab"
)

# the best design of studies/max-bandwidth-extended.toml (3-mass, PI SCA, servo feedback
# actuator, rotor velocity and load pressure feedback), given inline
DESIGN = """
[design]
kind = "3mass"

[design.values]
K_ls = 0.593436
K_P = 0.076175
K_I = 0.103142
f2_f1 = 0.772942
K_vR = 0.0172953
K_pL = 3.2969e-10

[design.structure]
sca = "PI"
feedback_actuator = "servo"
rotor_velocity_feedback = true
pressure_feedback = true
"""
RANGES = """
[ranges]
blade_mass = { pct = 30 }
blade_stiffness = "±30%"
blade_damping = { pct = 30 }
swashplate_mass = { pct = 20 }
swashplate_stiffness = { pct = 20 }
swashplate_damping = { pct = 20 }
"""
CONSTRAINTS = """
[[constraints]]
metric = "peak_db"
output = "x_R"
max = 1.0

[[constraints]]
metric = "phase_margin_deg"
min = 45.0

[[constraints]]
metric = "sine_flow_l_per_min"
max = "pump_share"
"""


def write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def sweep_text(samples=512, sampler="sobol", extra="", ranges=RANGES, design=DESIGN) -> str:
    return (
        f'[sweep]\nname = "t"\nseed = 3\nsamples = {samples}\nsampler = "{sampler}"\n'
        f'precision = "float64"\n{extra}\n{design}\n{ranges}\n{CONSTRAINTS}'
    )


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    sweep = load_sweep(write(folder, sweep_text()))
    summary = run_sweep(sweep, progress=False)
    table = pq.read_table(sweep.results_dir / "samples.parquet")
    return sweep, summary, table


def design_at(sweep: Sweep, row: dict) -> Design:
    d = sweep.design
    return Design(
        d.kind, d.params.replace(**{n: row[n] for n in sweep.variables}), d.structure, d.controller
    )


# --- the run ----------------------------------------------------------------------------------


def test_nominal_sample_reproduces_the_exact_evaluation(swept):
    sweep, summary, table = swept
    row = table.slice(0, 1).to_pylist()[0]
    assert row["sample"] == 0
    assert [row[n] for n in sweep.variables] == pytest.approx(list(sweep.nominal), rel=0, abs=0)
    ev = evaluate(sweep.design)
    x_r = ev.channels["x_R"]
    for key, exact in (
        ("x_R.bandwidth_hz", x_r.bandwidth_hz),
        ("x_R.peak_db", x_r.peak_db),
        ("x_R.peak_hz", x_r.peak_hz),
        ("phase_margin_deg", ev.margins.phase_margin_deg),
    ):
        assert row[key] == pytest.approx(exact, rel=1e-9), key
        assert summary["nominal"][key] == pytest.approx(exact, rel=1e-9), key
    assert summary["nominal"]["sine.flow_l_per_min"] == pytest.approx(
        ev.sine_usage.peak_flow_l_per_min, rel=1e-9
    )


def test_random_samples_agree_with_python_control(swept):
    sweep, _, table = swept
    rows = table.to_pylist()
    picks = np.random.default_rng(0).choice(np.arange(1, len(rows)), size=200, replace=False)
    compared = 0
    for i in picks:
        row = rows[i]
        if not row["stable"]:
            continue
        ss = design_at(sweep, row).state_space()
        a, b, c, d = ss.channel("x_R", "x_i")
        sys_ = control.ss(a, b[:, None], c[None, :], [[d]])
        dc = abs(float(sys_.dcgain()))
        bw = control.bandwidth(-sys_) / (2 * np.pi)  # python-control wants a positive DC gain
        assert row["x_R.bandwidth_hz"] == pytest.approx(bw, rel=1e-6)
        if row["x_R.has_peak"]:
            # the bracket from a grid of |C (jωI − A)⁻¹ B + D| (one batched numpy solve, not
            # python-control's one frequency at a time), the peak from python-control's G(s)
            f = np.logspace(-3, 3.5, 4000)
            jw = 2j * np.pi * f[:, None, None]
            x = np.linalg.solve(
                jw * np.eye(len(a)) - a, np.broadcast_to(b[:, None], (len(f), len(a), 1))
            )
            mag = np.abs((c @ x)[:, 0] + d)
            k = int(np.argmax(mag[1:-1])) + 1
            best = minimize_scalar(
                lambda lf, g=sys_: -np.abs(g(2j * np.pi * 10**lf)),
                bounds=(np.log10(f[k - 1]), np.log10(f[k + 1])),
                method="bounded",
                options={"xatol": 1e-12},
            )
            peak_db = 20 * np.log10(-best.fun / dc)
            assert row["x_R.peak_db"] == pytest.approx(peak_db, rel=1e-6, abs=1e-9)
            assert row["x_R.peak_hz"] == pytest.approx(10**best.x, rel=1e-4)
        compared += 1
    assert compared >= 190


def test_fast_engine_matches_batch_and_exact_margins(swept):
    sweep, _, table = swept
    rows = table.slice(0, 256).to_pylist()
    values = np.array([[r[n] for n in sweep.variables] for r in rows])
    from swashlab.design.analysis.batch import BatchEvaluator

    d = sweep.design
    batch = BatchEvaluator(d.kind, d.structure, d.params, d.controller, sweep.variables)
    ref = batch.evaluate(values)
    fast = SweepEvaluator(d, sweep.variables).evaluate(values)
    for key in fast:
        if key == "phase_margin_deg":
            continue
        np.testing.assert_allclose(fast[key], ref[key], rtol=1e-9, atol=0, err_msg=key)
    # the phase margin: every gain crossover (BatchEvaluator's grid can miss some)
    assert np.all(fast["phase_margin_deg"] <= ref["phase_margin_deg"] + 1e-9)
    for i in range(0, 256, 8):
        design = design_at(sweep, rows[i])
        a, b, c, dd = design.state_space(break_at_valve=True).channel("x_v_cmd", "x_v_break")
        exact = metrics.loop_margins(a, -b, c, -dd).phase_margin_deg
        assert fast["phase_margin_deg"][i] == pytest.approx(exact, rel=1e-9), i


def test_summary_parquet_and_plots(swept):
    sweep, summary, table = swept
    folder = sweep.results_dir
    assert table.num_rows == 513 and len(table.to_batches()) >= 1
    names = set(table.column_names)
    assert {"sample", *sweep.variables, "stable", "x_R.bandwidth_hz", "phase_margin_deg"} <= names
    assert {"sine.flow_l_per_min", "meets_constraints"} <= names
    meta = pq.ParquetFile(folder / "samples.parquet").metadata
    assert meta.num_rows == 513
    assert table.column("sample").to_pylist() == list(range(513))
    stored = json.loads((folder / "summary.json").read_text())
    assert (
        stored["sweep"]["samples"] == 512
        and stored["stable_fraction"] == summary["stable_fraction"]
    )
    drawn = table.slice(1)
    meets = np.asarray(drawn.column("meets_constraints"))
    assert stored["yield"]["fraction"] == pytest.approx(meets.mean())
    stable = np.asarray(drawn.column("stable"))
    bw = np.asarray(drawn.column("x_R.bandwidth_hz"))[stable]
    assert stored["percentiles"]["x_R.bandwidth_hz"]["p50"] == pytest.approx(np.median(bw))
    assert stored["worst_case"]["min_bandwidth_hz"]["value"] == pytest.approx(bw.min())
    worst = stored["worst_case"]["min_bandwidth_hz"]
    row = table.slice(worst["sample"], 1).to_pylist()[0]
    assert worst["parameters"] == {n: row[n] for n in sweep.variables}
    for name in ("summary.md", "histograms.png", *stored["files"]["plots"].values()):
        assert (folder / name).stat().st_size > 0
    assert not list(folder.glob("*.tmp"))


# --- samplers ---------------------------------------------------------------------------------

SMALL = """
[design]
kind = "2mass"
values = { K_ls = 0.147 }

[ranges]
rotor_mass = [12.0, 20.0]
rotor_stiffness = { pct = 25 }
rotor_damping = [20.0, 40.0]
"""


@pytest.mark.parametrize(
    "sampler, extra, count",
    [
        ("grid", "grid_points = 3", 27),
        ("vertices", "", 8),
        ("sobol", "", 64),
        ("lhs", "", 50),
        ("montecarlo", "", 50),
    ],
)
def test_each_sampler_gives_its_count_inside_the_box(tmp_path, sampler, extra, count):
    n = 64 if sampler == "sobol" else 50
    text = f'[sweep]\nname = "s"\nsamples = {n}\nsampler = "{sampler}"\n{extra}\n{SMALL}'
    sweep = load_sweep(write(tmp_path, text))
    assert sweep.row_count() == count
    summary = run_sweep(sweep, progress=False)
    table = pq.read_table(sweep.results_dir / "samples.parquet")
    assert table.num_rows == count + 1 and summary["sweep"]["samples"] == count
    values = np.array([table.column(v).to_numpy() for v in sweep.variables]).T[1:]
    assert np.all(values >= sweep.low) and np.all(values <= sweep.high)
    if sampler == "vertices":
        corners = {tuple(r) for r in values}
        assert len(corners) == 8
        assert all(
            v in (lo, hi)
            for r in values
            for v, lo, hi in zip(r, sweep.low, sweep.high, strict=True)
        )
    if sampler == "grid":
        for j in range(3):
            levels = np.linspace(sweep.low[j], sweep.high[j], 3)
            np.testing.assert_allclose(np.unique(values[:, j]), levels, rtol=1e-15)
        assert len({tuple(r) for r in values}) == 27


def test_sample_unit_chunks_and_reproducibility():
    for sampler in SAMPLERS:
        parts = list(
            sample_unit(sampler, 3, 27 if sampler == "grid" else 8, grid_points=3, chunk=5)
        )
        u = np.vstack(parts)
        assert u.shape[1] == 3 and np.all((u >= 0) & (u <= 1))
        assert max(len(p) for p in parts) <= 5
    a = np.vstack(list(sample_unit("sobol", 2, 100, seed=4, chunk=7)))
    b = np.vstack(list(sample_unit("sobol", 2, 100, seed=4, chunk=100)))
    np.testing.assert_array_equal(a, b)


# --- the design from a study's result -----------------------------------------------------------


def test_design_from_a_study_result_and_its_constraints(tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(
        '[study]\nname = "tiny"\nseed = 1\n[model]\nkind = "2mass"\n[structure]\nsca = "P"\n'
        '[[variables]]\nname = "K_ls"\nlow = 0.1\nhigh = 0.3\nstart = 0.147\n'
        '[[variables]]\nname = "K_P"\nlow = 0.0\nhigh = 2.0\nstart = 0.5\n'
        '[[constraints]]\nmetric = "peak_db"\noutput = "x_R"\nmax = 3.0\n'
        '[[constraints]]\nmetric = "stable"\n'
        '[optimizer]\nmethod = "none"\n'
    )
    text = '[sweep]\nname = "from-study"\nsamples = 32\n[design]\nstudy = "tiny.toml"\n'
    text += "[ranges]\nrotor_mass = { pct = 10 }\n"
    path = write(tmp_path, text)
    with pytest.raises(ValueError, match=r"design\.study: no result"):
        load_sweep(path)
    assert main(["study", "run", str(study), "--no-progress"]) == 0
    sweep = load_sweep(path)
    assert sweep.design.controller.sca_kp == 0.5 and sweep.design.params.layshaft_ratio == 0.147
    assert [c.label for c in sweep.constraints] == ["peak_db(x_R)", "stable"]
    summary = run_sweep(sweep, progress=False)
    assert summary["yield"]["constraints_from"] == "study tiny.toml"
    assert sweep.results_dir == tmp_path / "results" / "from-study"


def test_cli_summary_json_heatmap_and_samples(tmp_path, capsys):
    path = write(tmp_path, f'[sweep]\nname = "c"\nsamples = 40\n{SMALL}')
    assert main(["sweep", str(path), "--no-progress", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sweep"]["samples"] == 40
    args = ["sweep", str(path), "--no-progress", "--heatmap", "x_R.bandwidth_hz"]
    assert main([*args, "rotor_damping", "rotor_mass"]) == 0  # redrawn from the samples
    out = capsys.readouterr().out
    assert (
        "x_R bandwidth [Hz]" in out
        and "heatmap-x_R.bandwidth_hz-rotor_damping-rotor_mass.png" in out
    )
    assert (tmp_path / "results/c/heatmap-x_R.bandwidth_hz-rotor_damping-rotor_mass.png").exists()
    assert main(["sweep", str(path), "--no-progress", "--samples", "20"]) == 0
    assert json.loads((tmp_path / "results/c/summary.json").read_text())["sweep"]["samples"] == 20
    assert main([*args, "rotor_mass", "nope"]) == 2
    assert "swept parameter 'nope'" in capsys.readouterr().err


# --- bad files ----------------------------------------------------------------------------------

BAD = [
    (
        "lo > hi",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = [50.0, 30.0]"),
        "",
        "ranges.blade_mass",
        "low must be below high",
    ),
    (
        "lo = hi",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = [30.0, 30.0]"),
        "",
        "ranges.blade_mass",
        "low must be below high",
    ),
    (
        "mass <= 0",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = { pct = 120 }"),
        "",
        "ranges.blade_mass",
        "must be > 0 kg",
    ),
    (
        "negative end",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = [-1.0, 30.0]"),
        "",
        "ranges.blade_mass",
        "must be > 0 kg",
    ),
    (
        "unknown parameter",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mas = [1.0, 3.0]"),
        "",
        "ranges.blade_mas",
        "did you mean 'blade_mass'",
    ),
    (
        "no effect",
        RANGES + "rotor_mass = { pct = 10 }\n",
        "",
        "ranges.rotor_mass",
        "not read by the 3mass",
    ),
    (
        "NaN",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = [nan, 30.0]"),
        "",
        "ranges.blade_mass",
        "finite",
    ),
    (
        "inf pct",
        RANGES.replace("blade_mass = { pct = 30 }", "blade_mass = { pct = inf }"),
        "",
        "ranges.blade_mass",
        "finite",
    ),
]


def _bad(tmp_path: Path, text: str, field: str, problem: str) -> None:
    path = write(tmp_path, text, "bad.toml")
    assert SWASHLAB, "the swashlab console script is not installed"
    proc = subprocess.run(
        [SWASHLAB, "sweep", str(path), "--no-progress"], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and f": {field}:" in lines[0] and problem in lines[0], lines[0]
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("label, ranges, extra, field, problem", BAD, ids=[b[0] for b in BAD])
def test_bad_ranges_exit_2_naming_file_and_field(tmp_path, label, ranges, extra, field, problem):
    _bad(tmp_path, sweep_text(ranges=ranges, extra=extra), field, problem)


@pytest.mark.parametrize(
    "text, field, problem",
    [
        (sweep_text(sampler="halton"), "sweep.sampler", "unknown 'halton'"),
        (sweep_text().replace(DESIGN, ""), "design", "missing"),
        (sweep_text(design='[design]\nstudy = "nowhere.toml"\n'), "design.study", "no such study"),
        (sweep_text(extra="bogus = 1"), "sweep.bogus", "unknown key"),
        (sweep_text(samples=0), "sweep.samples", ">= 1"),
    ],
    ids=["sampler", "no design", "no study", "unknown key", "samples"],
)
def test_bad_tables_exit_2_naming_file_and_field(tmp_path, text, field, problem):
    _bad(tmp_path, text, field, problem)


def test_samples_override_is_refused_for_grid(tmp_path, capsys):
    path = write(tmp_path, f'[sweep]\nname = "g"\nsampler = "grid"\ngrid_points = 2\n{SMALL}')
    assert main(["sweep", str(path), "--samples", "10"]) == 2
    assert "--samples" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()


def test_compiled_matrices_match_the_interpreter(swept):
    sweep, _, table = swept
    values = np.array([[r[n] for n in sweep.variables] for r in table.slice(0, 64).to_pylist()])
    compiled = SweepEvaluator(sweep.design, sweep.variables)
    interpreted = SweepEvaluator(sweep.design, sweep.variables, compile=False)
    assert not interpreted.compiled and interpreted.function.reason == "not requested"
    a, b = compiled.matrices(values), interpreted.matrices(values)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-13, atol=1e-300, err_msg=key)


def test_design_from_a_gain_table_row(tmp_path):
    # A sweep can start from a gain-table row: the nominal sample reproduces that row's design.
    from swashlab.design.gaintable.table import row_design, table_from_result, write_table
    from swashlab.design.study.run import run_study
    from swashlab.design.study.schema import Study

    study = Study.from_dict(
        {
            "study": {"name": "one-row", "seed": 0, "results": str(tmp_path / "study")},
            "model": {"kind": "2mass"},
            "structure": {"sca": "P"},
            "controller": {"sca_kp": 0.7},
            "optimizer": {"method": "none"},
            "constraints": [{"metric": "stable"}],
        }
    )
    table = table_from_result(run_study(study))
    path = write_table(tmp_path / "table.json", table, "json")
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(
        '[sweep]\nname = "row"\nseed = 2\nsamples = 64\nsampler = "sobol"\n'
        f'results = "{tmp_path / "out"}"\n\n[design]\ntable = "{path}"\nrow = 0\n\n'
        '[ranges]\nrotor_mass = "±20%"\n'
    )
    sweep = load_sweep(sweep_file)
    summary = run_sweep(sweep, progress=False)
    expected = evaluate(row_design(table, 0)).channels["x_R"].bandwidth_hz
    assert summary["nominal"]["x_R.bandwidth_hz"] == pytest.approx(expected, rel=1e-9)
    # the same row named on the command line, over a file whose own design differs
    other = write(tmp_path, f'[sweep]\nname = "cl-row"\nsamples = 8\n{SMALL}', "other.toml")
    assert main(["sweep", str(other), "--no-progress", "--table", str(path), "--row", "0"]) == 0
    stored = json.loads((tmp_path / "results" / "cl-row" / "summary.json").read_text())
    assert stored["design"]["from"] == "gain table"
    assert stored["nominal"]["x_R.bandwidth_hz"] == pytest.approx(expected, rel=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text(sweep_file.read_text().replace("row = 0", "row = 5"))
    from swashlab.design.study.schema import StudyError

    with pytest.raises(StudyError, match=r"design\.row"):
        run_sweep(load_sweep(bad), progress=False)


@pytest.mark.parametrize("engine", ["fast", "batch"])
def test_usage_frequency_reads_the_limits_at_one_promised_frequency(tmp_path, engine):
    # A robust design promises one bandwidth everywhere: with usage_frequency_hz every sample's
    # 1 cm sine is at that frequency — each row equals evaluate(..., usage_frequency_hz=f).
    from swashlab.design.robustness.sweep import Engine

    sweep = load_sweep(write(tmp_path, sweep_text(samples=16, extra="usage_frequency_hz = 2.5")))
    assert sweep.usage_frequency_hz == 2.5
    rows = [
        dict(zip(sweep.variables, v, strict=True))
        for v in sweep.low + np.linspace(0, 1, 5)[:, None] * (sweep.high - sweep.low)
    ]
    values = np.array([[r[n] for n in sweep.variables] for r in rows])
    out = Engine(sweep, engine)(values)
    for i, row in enumerate(rows):
        own = evaluate(design_at(sweep, row))
        ev = evaluate(design_at(sweep, row), usage_frequency_hz=2.5)
        assert abs(own.channels["x_R"].bandwidth_hz - 2.5) > 0.1  # the readings differ
        assert out["sine.flow_l_per_min"][i] == pytest.approx(
            ev.sine_usage.peak_flow_l_per_min, rel=1e-9
        )
        assert out["sine.spool_opening_m"][i] == pytest.approx(ev.sine_usage.peaks["x_v"], rel=1e-9)


def test_design_from_the_command_line(tmp_path, capsys):
    # --set changes design values on top of the file's design, --study / --table replace it;
    # the nominal sample is then that design's exact evaluation.
    from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
    from swashlab.models import thesis

    path = write(tmp_path, f'[sweep]\nname = "cl"\nsamples = 16\n{SMALL}')
    assert main(["sweep", str(path), "--no-progress", "--json", "--set", "K_ls=0.3"]) == 0
    data = json.loads(capsys.readouterr().out)
    reference = evaluate(
        Design(
            "2mass",
            thesis(layshaft_ratio=0.3),
            ControllerStructure(),
            ControllerParameters.default(),
        )
    )
    assert data["nominal"]["x_R.bandwidth_hz"] == pytest.approx(
        reference.channels["x_R"].bandwidth_hz, rel=1e-9
    )
    assert data["design"]["overrides"] == {"K_ls": 0.3}

    study = tmp_path / "tiny.toml"
    study.write_text(
        '[study]\nname = "tiny"\nseed = 1\n[model]\nkind = "2mass"\n[structure]\nsca = "P"\n'
        '[controller]\nsca_kp = 0.8\n[optimizer]\nmethod = "none"\n'
        '[[constraints]]\nmetric = "stable"\n'
    )
    assert main(["study", "run", str(study), "--no-progress"]) == 0
    capsys.readouterr()
    args = ["sweep", str(path), "--no-progress", "--json", "--study", str(study)]
    assert main([*args, "--set", "K_P=0.4"]) == 0
    data = json.loads(capsys.readouterr().out)
    reference = evaluate(
        Design(
            "2mass",
            thesis(),
            ControllerStructure(sca="P"),
            ControllerParameters.default(sca_kp=0.4),
        )
    )
    assert data["design"]["from"] == "study" and data["design"]["controller"]["sca_kp"] == 0.4
    assert data["nominal"]["x_R.bandwidth_hz"] == pytest.approx(
        reference.channels["x_R"].bandwidth_hz, rel=1e-9
    )


@pytest.mark.parametrize(
    "setting, field, problem",
    [
        ("blade_mas=3", "--set blade_mas", "did you mean 'blade_mass'"),
        ("rotor_mass=-1", "--set rotor_mass", "must be > 0 kg"),
        ("K_ls=nan", "--set K_ls", "finite"),
        ("K_P=1", "--set K_P", "needs"),
        ("K_ls", "--set", "expected NAME=VALUE"),
    ],
)
def test_bad_command_line_design_is_one_line_and_writes_nothing(tmp_path, setting, field, problem):
    path = write(tmp_path, f'[sweep]\nname = "cl"\nsamples = 16\n{SMALL}')
    proc = subprocess.run(
        [SWASHLAB, "sweep", str(path), "--no-progress", "--set", setting],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and problem in lines[0], lines
    assert not (tmp_path / "results").exists()


# --- resuming an interrupted sweep ------------------------------------------------------------

RESUME_CHUNK = 256  # 2000 samples + the nominal: chunks of 257, 6 × 256 and 208 rows
RESUME_ROWS = [257, *[256] * 6, 208]


def _counted(monkeypatch) -> list:
    """Record every chunk the engine evaluates (its values, in whatever order the threads take
    them). The fast engine also reports a made-up number of fallbacks per chunk (rows % 5 + 1),
    so that their total must survive an interruption too."""
    from swashlab.design.robustness.sweep.engine import Engine

    evaluated: list = []
    evaluate, metrics = Engine.evaluate, SweepEvaluator.metrics

    def counted(self, values):
        evaluated.append(np.array(values))
        return evaluate(self, values)

    def metrics_with_fallbacks(self, m, values):
        self._fell_back("robust_channel", values.shape[0] % 5 + 1)
        return metrics(self, m, values)

    monkeypatch.setattr(Engine, "evaluate", counted)
    monkeypatch.setattr(SweepEvaluator, "metrics", metrics_with_fallbacks)
    return evaluated


def _interrupted_after(monkeypatch, chunks: int) -> None:
    """Ctrl-C in the main thread as chunk number ``chunks`` (from 0) comes out of the engine."""
    from swashlab.design.robustness.sweep import run as run_module

    evaluated = run_module._evaluated

    def interrupted(items, engine, threads):
        for k, item in enumerate(evaluated(items, engine, threads)):
            if k == chunks:
                raise KeyboardInterrupt
            yield item

    _counted(monkeypatch)
    monkeypatch.setattr(run_module, "_evaluated", interrupted)


def _without_run(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("timing", "provenance")}


@pytest.mark.parametrize("threads, precision", [(1, "float32"), (2, "float32"), (1, "float64")])
def test_an_interrupted_sweep_resumes_with_the_same_results(
    tmp_path, monkeypatch, threads, precision
):
    text = sweep_text(samples=2000).replace('"float64"', f'"{precision}"')
    sweep = load_sweep(write(tmp_path, text))
    run = {"progress": False, "chunk": RESUME_CHUNK, "threads": threads}
    with monkeypatch.context() as m:
        whole = _counted(m)
        reference = run_sweep(sweep, results_dir=tmp_path / "whole", **run)
    assert sorted(len(v) for v in whole) == sorted(RESUME_ROWS)  # threads: any order
    assert reference["timing"]["resumed_chunks"] == 0 and reference["timing"]["chunks"] == 8
    assert reference["engine"]["fallback_samples"]["robust_channel"] == 19  # 3 + 6 × 2 + 4

    folder = tmp_path / "resumed"
    with monkeypatch.context() as m:
        _interrupted_after(m, 3)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(sweep, results_dir=folder, **run)
    parts = folder / "samples.parts"
    progress = json.loads((parts / "progress.json").read_text())
    assert progress["chunks"] == 3 and progress["fingerprint"]["samples"] == 2000
    assert sorted(p.name for p in parts.glob("part-*")) == [
        f"part-{i:06d}.parquet" for i in range(3)
    ]
    assert not (folder / "samples.parquet").exists()

    heard = []

    class Heard(Progress):
        def phase(self, name, total=None, unit=""):
            heard.append(("phase", total, unit))

        def step(self, done, state=None, **shown):
            heard.append(("step", done, shown["samples"]))

        def note(self, text):
            heard.append(("note", text))

    with monkeypatch.context() as m:
        evaluated = _counted(m)
        summary = run_sweep(sweep, results_dir=folder, **{**run, "progress": Heard()})
    # only chunks 3..7 were evaluated: samples 769..2000, each once; the bar started there
    assert sorted(len(v) for v in evaluated) == sorted(RESUME_ROWS[3:])
    table = pq.read_table(folder / "samples.parquet")
    params = np.column_stack([table.column(n).to_numpy() for n in sweep.variables])
    rows = sorted(map(tuple, np.vstack(evaluated)))
    assert rows == sorted(map(tuple, params[769:])) and len(set(rows)) == 2001 - 769
    # the progress said so: 3 of 8 chunks resumed, then a phase of the 5 left, from sample 769
    assert ("phase", 5, "chunks") in heard
    assert any(h[0] == "note" and "resumed 3 of 8 chunks (769 samples)" in h[1] for h in heard)
    steps = [h for h in heard if h[0] == "step"]
    assert [h[1] for h in steps] == [1, 2, 3, 4, 5] and steps[-1][2] == 2001
    assert steps[0][2] == 769 + RESUME_ROWS[3]
    assert summary["timing"]["resumed_chunks"] == 3 and summary["timing"]["chunks"] == 8
    assert summary["engine"]["fallback_samples"]["robust_channel"] == 19

    expected = pq.read_table(tmp_path / "whole" / "samples.parquet")
    assert table.schema.equals(expected.schema, check_metadata=True)
    assert table.num_rows == 2001 and table.equals(expected)
    assert pq.ParquetFile(folder / "samples.parquet").num_row_groups == 8
    assert table.column("sample").to_pylist() == list(range(2001))
    if precision == "float32":
        assert str(table.schema.field("x_R.bandwidth_hz").type) == "float"
    stored = json.loads((folder / "summary.json").read_text())
    assert stored["timing"]["resumed_chunks"] == 3
    reference_stored = json.loads((tmp_path / "whole" / "summary.json").read_text())
    assert _without_run(stored) == _without_run(reference_stored)
    assert stored["yield"]["count"] == int(np.sum(table.column("meets_constraints")[1:]))
    assert 0 < stored["yield"]["count"] < 2000
    assert not parts.exists() and not list(folder.glob("*.tmp"))


def test_a_changed_sweep_does_not_reuse_the_stored_chunks(tmp_path, monkeypatch):
    path = write(tmp_path, sweep_text(samples=2000))
    folder = load_sweep(path).results_dir
    run = {"progress": False, "chunk": RESUME_CHUNK}

    def interrupted() -> None:
        with monkeypatch.context() as m:
            _interrupted_after(m, 3)
            with pytest.raises(KeyboardInterrupt):
                run_sweep(load_sweep(path), **run)
        assert json.loads((folder / "samples.parts/progress.json").read_text())["chunks"] == 3

    # another sample count: every chunk evaluated afresh
    interrupted()
    with monkeypatch.context() as m:
        evaluated = _counted(m)
        summary = run_sweep(load_sweep(path).with_samples(1500), **run)
    assert sum(len(v) for v in evaluated) == 1501 and summary["timing"]["resumed_chunks"] == 0
    assert pq.read_table(folder / "samples.parquet").num_rows == 1501
    assert not (folder / "samples.parts").exists()

    # a --set override (the same file, folder, count and chunks): nothing replayed either
    interrupted()
    changed = load_sweep(path, overrides={"K_ls": 0.5})
    with monkeypatch.context() as m:
        evaluated = _counted(m)
        summary = run_sweep(changed, **run)
    assert [len(v) for v in evaluated] == RESUME_ROWS and summary["timing"]["resumed_chunks"] == 0
    with monkeypatch.context() as m:  # the same made-up fallbacks
        _counted(m)
        fresh = run_sweep(changed, results_dir=tmp_path / "fresh", **run)
        plain = run_sweep(load_sweep(path), results_dir=tmp_path / "plain", **run)
    assert _without_run(summary) == _without_run(fresh)
    table = pq.read_table(folder / "samples.parquet")
    assert table.equals(pq.read_table(tmp_path / "fresh" / "samples.parquet"))
    assert summary["nominal"]["x_R.bandwidth_hz"] != plain["nominal"]["x_R.bandwidth_hz"]

    # the same sweep with a damaged part: the parts before it are replayed, the rest evaluated
    interrupted()
    (folder / "samples.parts/part-000001.parquet").write_bytes(b"not parquet")
    with monkeypatch.context() as m:
        evaluated = _counted(m)
        summary = run_sweep(load_sweep(path), **run)
    assert [len(v) for v in evaluated] == RESUME_ROWS[1:]
    assert summary["timing"]["resumed_chunks"] == 1
    assert _without_run(summary) == _without_run(plain)
    assert pq.read_table(folder / "samples.parquet").equals(
        pq.read_table(tmp_path / "plain" / "samples.parquet")
    )
