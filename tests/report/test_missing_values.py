"""Issue 14, finding 5: a figure a design does not have prints as the report's "–", never nan."""

import re
import subprocess
import sys
from pathlib import Path

from swashlab.design.cli.output import MISSING, number, table
from swashlab.design.report.reading import fmt

SWASHLAB = Path(sys.executable).parent / "swashlab"


def run(*args: str) -> str:
    proc = subprocess.run([str(SWASHLAB), *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_the_cli_and_the_report_print_an_absent_figure_alike():
    assert MISSING == fmt(None) == "–"
    assert number(float("nan"), ".1f") == number(None, ".1f") == MISSING
    assert number(0.00123, ".2f", 1e3) == "1.23"
    assert table(["a"], [(float("nan"),)]).splitlines()[-1] == MISSING


def test_evaluate_prints_no_nan_for_the_absent_sca():
    out = run("evaluate", "3mass")
    step = next(line for line in out.splitlines() if line.startswith("step 1 cm"))
    assert not re.search(r"\bnan\b", out) and step.split()[-2:] == [MISSING, MISSING]


def test_strategies_print_no_nan_without_a_feedback_actuator():
    out = run("strategies", "3mass", "--feedback-actuator", "ideal")
    assert not re.search(r"\bnan\b", out) and MISSING in out
