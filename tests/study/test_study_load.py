"""Studies on the load metrics: dynamic stiffness as objective and constraint (tiny budgets)."""

import numpy as np
import pytest

from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.analysis.load import LOAD_KEYS, load_metrics
from swashlab.design.study.run import exact_metric, run_study
from swashlab.design.study.schema import Study
from swashlab.models import thesis


def _stiffness_study(tmp_path, low: float) -> Study:
    return Study.from_dict(
        {
            "study": {"name": "stiff", "seed": 7, "results": str(tmp_path / "stiff")},
            "model": {"kind": "2mass"},
            "variables": [{"name": "K_ls", "low": 0.05, "high": 0.3, "log": True}],
            "objectives": [
                {"metric": "load_stiffness_min_n_per_m", "output": "x_p", "direction": "maximize"}
            ],
            "constraints": [
                {"metric": "stable"},
                {"metric": "load_stiffness_n_per_m_at_10hz", "output": "x_R", "min": low},
            ],
            "optimizer": {"method": "optuna-tpe", "trials": 32, "batch_size": 16},
        }
    )


def test_a_study_maximises_the_dynamic_stiffness_under_a_load_constraint(tmp_path):
    record = run_study(_stiffness_study(tmp_path, 1e5))
    best = record["best"]
    assert best["feasible"], best["constraints"]
    k_ls = best["variables"]["layshaft_ratio"]
    # the recorded metrics are the exact path's at the recorded design
    ev = evaluate(Design("2mass", thesis(layshaft_ratio=k_ls)))
    value = best["objectives"]["load_stiffness_min_n_per_m(x_p)"]
    assert value == pytest.approx(exact_metric(ev, "load_stiffness_min_n_per_m", "x_p"), rel=1e-12)
    # against an exact grid over the box: 32 TPE trials find the stiffest design within 5 %
    grid = np.geomspace(0.05, 0.3, 25)
    stiff = [
        load_metrics(Design("2mass", thesis(layshaft_ratio=k)).state_space(), "x_p")[LOAD_KEYS[0]]
        for k in grid
    ]
    assert value >= 0.95 * np.nanmax(stiff)
    # an unreachable bound on the rotor output's stiffness leaves no feasible design
    record = run_study(_stiffness_study(tmp_path / "b", 1e12))
    assert not record["best"]["feasible"]
    (row,) = [r for r in record["best"]["constraints"] if r["constraint"].startswith("load")]
    assert row["constraint"] == "load_stiffness_n_per_m_at_10hz(x_R)" and not row["satisfied"]
