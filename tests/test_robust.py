"""Robust (multi-model) design on a small 2-mass problem: the worst case over a parameter box."""

import pytest

from swashlab.design.study import Study
from swashlab.design.study_run import run_study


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
