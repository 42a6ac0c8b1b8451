"""Issue 14, finding 3: every usage figure is printed beside its hardware limit, steps included."""

import json
import subprocess
import sys
from pathlib import Path

from swashlab.models import thesis

SWASHLAB = Path(sys.executable).parent / "swashlab"


def run(*args: str) -> str:
    proc = subprocess.run([str(SWASHLAB), *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_evaluate_json_flags_each_usage_figure_against_its_limit():
    data = json.loads(run("evaluate", "3mass", "--json"))
    p = thesis()
    limits = {
        "x_v": p.valve_max_opening,
        "Q_L": 59.2 / 3.0,  # thesis table 3.5: 59.2 L/min shared by three FCAs
        "x_p": p.piston_half_stroke,
    }
    flags = []
    for key in ("sine_usage", "step_usage"):
        usage = data[key]
        values = {"x_v": usage["peaks"]["x_v"], "Q_L": usage["peak_flow_l_per_min"]}
        values["x_p"] = usage["peaks"]["x_p"]
        for signal, limit in limits.items():
            check = usage["limits"][signal]
            assert check["value"] == values[signal]
            assert abs(check["limit"] - limit) < 1e-9 * limit
            assert check["within_limit"] is (values[signal] <= limit)
            flags.append(check["within_limit"])
    # the default design's 1 cm step draws ~25 L/min, more than the 19.73 L/min share
    assert data["step_usage"]["peak_flow_l_per_min"] > limits["Q_L"]
    assert data["within_limits"] is all(flags) is False


def test_evaluate_table_marks_the_step_figure_over_its_limit():
    out = run("evaluate", "3mass")
    step = next(line for line in out.splitlines() if line.startswith("step 1 cm"))
    sine = next(line for line in out.splitlines() if line.startswith("sine 1 cm"))
    assert step.count("(over)") == 1 and "(over)" not in sine
    assert "within limits: NO (step 1 cm: flow over its limit)" in out


FIXED_TOML = """\
[study]
name = "fixed"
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


def test_report_does_not_call_a_design_within_limits_when_its_step_is_over(tmp_path):
    from swashlab.design.report import write_report
    from swashlab.design.study.run import load_result, run_study
    from swashlab.design.study.schema import load_study

    (tmp_path / "fixed.toml").write_text(FIXED_TOML, encoding="utf-8")
    study = load_study(tmp_path / "fixed.toml")
    run_study(study)
    record = load_result(study.results_dir)
    out = write_report([record], tmp_path / "report")
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    best = next(row for row in summary["comparison"] if row["kind"] == "best")
    m = best["metrics"]
    pump_share = 59.2 / 3.0  # L/min, thesis table 3.5 over three FCAs
    # the sine constraints hold, the printed 1 cm step's flow does not
    assert m["sine.flow_l_per_min"] <= pump_share < m["step.flow_l_per_min"]
    assert best["within_physical_limits"] is False
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "(over)" in md
