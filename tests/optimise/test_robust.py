"""Robust (multi-model) design on a small 2-mass problem: the worst case over a parameter box."""

import numpy as np
import pytest

from swashlab.design.analysis.batch import BatchEvaluator
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.design.optimise.robust import RobustEvaluator, sample_set, usable_bandwidth
from swashlab.design.optimise.search import ConstraintSpec, ObjectiveSpec
from swashlab.design.study.run import run_study
from swashlab.design.study.schema import Study
from swashlab.models import thesis

USAGE_KEYS = {"x_v": "spool_opening_m", "Q_L": "flow_l_per_min", "x_p": "piston_travel_m"}


@pytest.mark.parametrize("usage_at", ["guaranteed", "each_sample"])
def test_usage_is_read_at_the_guaranteed_or_each_samples_bandwidth(usage_at):
    # Reference: the one-at-a-time evaluate() of every (design, sample) pair, its pilot sine at
    # the design's worst bandwidth over the samples (guaranteed) or at the pair's own (default).
    params, ctrl = thesis(), ControllerParameters.default()
    structure = ControllerStructure(sca="P", rotor_velocity_feedback=True)
    names, samples = sample_set(
        params,
        {"rotor_mass": (30.0, 50.0), "rotor_stiffness": (6e3, 1.1e4)},
        vertices=True,
        samples=3,
        seed=1,
    )
    variables = ("layshaft_ratio", "sca_kp", "rotor_velocity_gain")
    batch = BatchEvaluator("2mass", structure, params, ctrl, (*variables, *names))
    objective = ObjectiveSpec("x_R.bandwidth_hz", "maximize")
    robust = RobustEvaluator(batch, len(variables), samples, [objective], [], usage_at)
    designs = np.array([[0.147, 0.5, 0.02], [0.3, 1.0, 0.05]])
    full = robust.per_sample(designs)
    for i, design in enumerate(designs):
        gains = dict(zip(variables[1:], design[1:], strict=True))
        pairs = [
            Design(
                "2mass",
                params.replace(layshaft_ratio=design[0], **dict(zip(names, sample, strict=True))),
                structure,
                ctrl.replace(**gains),
            )
            for sample in samples
        ]
        evs = [evaluate(d) for d in pairs]
        assert all(ev.stable for ev in evs)
        own = [ev.channels["x_R"].bandwidth_hz for ev in evs]
        worst = min(own)
        assert max(own) > 1.2 * worst  # the two readings differ on this box
        for j, d in enumerate(pairs):
            ev = evaluate(d, usage_frequency_hz=worst) if usage_at == "guaranteed" else evs[j]
            assert ev.sine_usage.frequency_hz <= evs[j].channels["x_R"].bandwidth_hz * (1 + 1e-12)
            for signal, key in USAGE_KEYS.items():
                reference = ev.sine_usage.peaks[signal] * (6e4 if signal == "Q_L" else 1.0)
                assert full[f"sine.{key}"][i, j] == pytest.approx(reference, rel=1e-9), (i, j, key)


def _study(tmp_path) -> Study:
    return Study.from_dict(
        {
            "study": {"name": "robust-small", "seed": 3, "results": str(tmp_path / "r")},
            "model": {"kind": "2mass"},
            "structure": {"sca": "P", "rotor_velocity_feedback": True},
            "variables": [
                {"name": "K_ls", "low": 0.02, "high": 0.5, "log": True},
                {"name": "K_P", "low": 0.0, "high": 3.0},
                {"name": "K_vR", "low": -0.2, "high": 0.2},
            ],
            "objectives": [{"metric": "bandwidth_hz", "output": "x_R", "direction": "maximize"}],
            "constraints": [
                {"metric": "peak_db", "output": "x_R", "max": 2.0},
                {"metric": "stable"},
                {"metric": "phase_margin_deg", "min": 45.0},
                {"metric": "sine_flow_l_per_min", "max": "pump_share"},
            ],
            "optimizer": {
                "method": "optuna+ipopt",
                "trials": 128,
                "quick_trials": 128,
                "batch_size": 64,
                "starts": 2,
                "quick_starts": 2,
                "max_iter": 150,
            },
            "robust": {
                "ranges": {"rotor_mass": 30.0, "rotor_stiffness": 30.0, "rotor_damping": 30.0},
                "vertices": True,
                "samples": 0,
            },
        }
    )


def test_robust_design_holds_on_every_sample_and_beats_the_nominal_worst_case(tmp_path):
    record = run_study(_study(tmp_path), quick=True)
    robust = record["robust"]
    assert robust["samples"] == 1 + 8  # nominal + the 2^3 vertices
    design, nominal = robust["robust_design"], robust["nominal_optimum"]
    key = "x_R.bandwidth_hz"
    assert design["samples_violating_constraints"] == 0, record["optimizer_status"]
    assert design["worst_feasible_" + key] == pytest.approx(design["worst_" + key])
    # the nominal optimum either breaks a constraint somewhere in the box, or its worst case is
    # no better than the robust design's
    if nominal["samples_violating_constraints"] == 0:
        assert design["worst_" + key] >= nominal["worst_" + key] * (1 - 1e-3)
    else:
        assert nominal["worst_feasible_" + key] is None
    # what robustness costs at the nominal plant is reported (and is not negative by much)
    assert record["robust"]["cost_at_nominal"] > -1e-3 * nominal["nominal_" + key]
    # the search's time splits into its batched evaluations and its sampler's own cost per trial
    optuna = record["optimizer_status"]["optuna"]
    assert 0 < optuna["evaluate_seconds"] < optuna["seconds"]
    split = optuna["evaluate_seconds"] + optuna["sampler_seconds_per_trial"] * 128
    assert split == pytest.approx(optuna["seconds"], rel=1e-9)
    assert optuna["evaluate_seconds_per_trial"] == pytest.approx(optuna["evaluate_seconds"] / 128)


def test_usable_bandwidth_is_where_the_1cm_sine_reaches_the_pump_share():
    # A 2-mass design whose 1 cm sine at its own bandwidth needs more than a small pump's share:
    # the usable bandwidth is the frequency where one-at-a-time evaluate() says the flow equals
    # the share exactly, below the −3 dB bandwidth; with a generous share it is the bandwidth.
    params, ctrl = thesis(), ControllerParameters.default()
    structure = ControllerStructure(sca="P")
    batch = BatchEvaluator("2mass", structure, params, ctrl, ("layshaft_ratio", "sca_kp"))
    nominal = np.empty((1, 0))
    objective = ObjectiveSpec("x_R.bandwidth_hz", "maximize")
    robust = RobustEvaluator(batch, 2, nominal, [objective], [])
    design = [0.4, 1.0]
    fast = Design("2mass", params.replace(layshaft_ratio=0.4), structure, ctrl.replace(sca_kp=1.0))
    ev = evaluate(fast)
    bandwidth = ev.channels["x_R"].bandwidth_hz
    flow_at_bandwidth = ev.sine_usage.peak_flow_l_per_min
    share = 0.6 * flow_at_bandwidth  # a smaller pump than the datasheet's

    pump = ConstraintSpec("sine.flow_l_per_min", max=share)
    f = usable_bandwidth(robust, design, 0, [pump])
    assert f < bandwidth
    at_f = evaluate(fast, usage_frequency_hz=f)
    assert at_f.sine_usage.peak_flow_l_per_min == pytest.approx(share, rel=1e-5)

    roomy = ConstraintSpec("sine.flow_l_per_min", max=2 * flow_at_bandwidth)
    assert usable_bandwidth(robust, design, 0, [roomy]) == pytest.approx(bandwidth, rel=1e-9)


def test_shipped_robust_study_beats_the_nominal_optimums_worst_case(tmp_path):
    # The shipped robust-bandwidth.toml at its quick budget: the robust design holds every
    # constraint on every sample, and its worst bandwidth beats the nominal optimum's raw worst
    # case (which also breaks the 3 dB peak somewhere in the box); both re-checked one at a time.
    from pathlib import Path

    from swashlab.design.study.schema import load_study

    shipped = Path(__file__).resolve().parents[2] / "studies" / "robust-bandwidth.toml"
    copy = tmp_path / shipped.name  # results land beside the copy
    copy.write_text(shipped.read_text(encoding="utf-8"), encoding="utf-8")
    study = load_study(copy)
    record = run_study(study, quick=True)
    info = record["robust"]
    key = "x_R.bandwidth_hz"
    robust, nominal = info["robust_design"], info["nominal_optimum"]
    assert info["usage_at"] == "guaranteed"
    assert robust["samples_violating_constraints"] == 0, record["optimizer_status"]
    assert nominal["samples_violating_constraints"] > 0
    assert robust["worst_" + key] > nominal["worst_" + key]
    assert record["best"]["feasible"], record["best"]["constraints"]

    params = study.plant_parameters()
    for entry in (robust, nominal):
        worst = params.replace(**entry["worst_sample"])
        values = entry["variables"]
        design = Design(
            "3mass",
            worst.replace(layshaft_ratio=values["layshaft_ratio"]),
            study.structure(),
            study.controller_parameters(values),
        )
        ev = evaluate(design)
        assert ev.channels["x_R"].bandwidth_hz == pytest.approx(entry["worst_" + key], rel=1e-9)
    # the nominal optimum meets the pump share at its own bandwidth: its 1 cm bandwidth is it
    assert nominal["nominal_usable_" + key] == pytest.approx(nominal["nominal_" + key], rel=1e-5)
    assert robust["nominal_usable_" + key] <= robust["nominal_" + key]
    assert info["cost_at_nominal"] == pytest.approx(
        nominal["nominal_usable_" + key] - robust["nominal_usable_" + key]
    )

    # reading the usage limits at the guaranteed bandwidth t is enough: on every sample the
    # 1 cm sine stays within them at every frequency up to t (python-control, one at a time,
    # on the worst-flow samples would say the same; here the batched path on a dense grid)
    from swashlab.design.study.run import StudyContext, optuna_specs

    ctx = StudyContext(study)
    names, samples = sample_set(
        ctx.params,
        study.robust.box(ctx.params),
        vertices=True,
        samples=study.robust.samples,
        seed=study.study.seed,
    )
    batch = BatchEvaluator(
        ctx.kind, ctx.structure, ctx.params, ctx.controller, (*ctx.variables, *names)
    )
    _, _, constraints = optuna_specs(ctx)
    usage = [c for c in constraints if c.key.startswith("sine.")]
    t = robust["worst_" + key]
    grid = np.linspace(0.05, t, 60)
    rows = np.array([[*robust["variables"].values(), *sample] for sample in samples for _ in grid])
    used = batch.usage(rows, np.tile(grid, len(samples)))
    assert max(float(np.max(used[c.key] / c.max)) for c in usage) <= 1 + 1e-6

    # a sweep of this design reads the usage limits at the same guaranteed bandwidth
    from swashlab.design.robustness.sweep import load_sweep

    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(
        '[sweep]\nname = "s"\nsamples = 8\n[design]\nstudy = "robust-bandwidth.toml"\n'
        "[ranges]\nblade_mass = { pct = 30 }\n",
        encoding="utf-8",
    )
    assert load_sweep(sweep_file).usage_frequency_hz == pytest.approx(robust["worst_" + key])


def test_optuna_only_robust_design_is_feasible_only_on_every_sample(tmp_path):
    # method = optuna-tpe (no IPOPT exchange): the record's best design counts as feasible only
    # when every constraint holds on every sample, whatever its nominal check says.
    data = _study(tmp_path).to_dict()
    data["optimizer"]["method"] = "optuna-tpe"
    record = run_study(Study.from_dict(data), quick=True)
    best, robust = record["best"], record["robust"]["robust_design"]
    assert "feasible_at_nominal" in best
    assert best["feasible"] == (
        best["feasible_at_nominal"] and robust["samples_violating_constraints"] == 0
    )
    if robust["samples_violating_constraints"]:
        assert "violates a constraint" in best["source"]
        assert not any(r.get("dominated_by_best") for r in record.get("thesis_strategies", []))
