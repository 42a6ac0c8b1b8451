"""One error base class: the CLI turns a SwashlabError into one line and exit 2, and anything else
into a traceback and exit 1 (a bug is never reported as bad input)."""

import subprocess
import sys
import textwrap

import pytest

from swashlab.design import BadInput, NotFound, PlanChanged, SwashlabError
from swashlab.design.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, main
from swashlab.design.cli import kinematics as kinematics_command
from swashlab.design.records import read_toml
from swashlab.design.study.schema import StudyError
from swashlab.models import errors, thesis

KINEMATICS = ["kinematics", "--col", "0", "--lon", "0", "--lat", "0"]


def _raising(exc: BaseException):
    def run(args):
        raise exc

    return run


def test_the_command_runs_when_nothing_is_patched(capsys):
    assert main(KINEMATICS) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    "exc",
    [
        BadInput("--col: must be finite, got nan"),
        PlanChanged("results/x: the stored trials were made for another problem"),
        NotFound("results/x/result.json: no result yet"),
        errors.FileError("study.toml", "variables[0].low", "must be\nbelow high"),
        errors.MissingFile("sweep.toml", "", "no such sweep file"),
        errors.FilePlanChanged("study.toml", "study.name", "holds trials of a different problem"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_swashlab_error_is_one_line_and_exit_2(monkeypatch, capsys, exc):
    monkeypatch.setattr(kinematics_command, "_run", _raising(exc))
    assert main(KINEMATICS) == EXIT_BAD_INPUT == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [f"swashlab: error: {exc}"]
    assert "Traceback" not in err


@pytest.mark.parametrize("exc", [KeyError("x_R"), ZeroDivisionError("float division by zero")])
def test_an_internal_bug_is_a_traceback_and_not_exit_2(monkeypatch, capsys, exc):
    monkeypatch.setattr(kinematics_command, "_run", _raising(exc))
    code = main(KINEMATICS)
    assert code == EXIT_INTERNAL and code not in (0, EXIT_BAD_INPUT)
    out, err = capsys.readouterr()
    assert out == ""
    assert "Traceback (most recent call last)" in err and type(exc).__name__ in err
    assert "internal error" in err.splitlines()[-1]
    assert "swashlab: error:" not in err


def test_a_plain_value_error_is_a_bug_too(monkeypatch, capsys):
    # only SwashlabError means "your input": a ValueError from inside swashlab or a library
    # is not dressed up as one
    monkeypatch.setattr(kinematics_command, "_run", _raising(ValueError("math domain error")))
    assert main(KINEMATICS) == EXIT_INTERNAL
    assert "Traceback" in capsys.readouterr().err


def test_the_process_exit_codes_of_a_bug_and_of_bad_input():
    bug = textwrap.dedent(
        """
        import sys
        from swashlab.design.cli import kinematics, main
        def run(args):
            return 1 / 0
        kinematics._run = run
        sys.exit(main(["kinematics", "--col", "0", "--lon", "0", "--lat", "0"]))
        """
    )
    proc = subprocess.run([sys.executable, "-c", bug], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "ZeroDivisionError" in proc.stderr, proc.stderr
    bad = "import sys; from swashlab.design.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["model", "show", "2mass", "--param", "piston_mass=-1"]
    proc = subprocess.run(
        [sys.executable, "-c", bad, *argv], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        "swashlab: error: parameter piston_mass: must be > 0 kg, got -1.0"
    ]


def test_a_negative_mass_via_param_is_one_line_and_exit_2(capsys):
    assert main(["model", "show", "2mass", "--param", "rotor_mass=-5"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == [
        "swashlab: error: parameter rotor_mass: must be > 0 kg, got -5.0"
    ]


def test_a_usage_error_is_bad_input(capsys):
    assert main(["kinematics", "--col", "abc"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("swashlab: error: argument --col")


def test_the_kinds_and_the_old_names():
    assert issubclass(BadInput, SwashlabError) and issubclass(BadInput, ValueError)
    assert issubclass(PlanChanged, SwashlabError) and not issubclass(PlanChanged, BadInput)
    assert issubclass(NotFound, SwashlabError) and not issubclass(NotFound, BadInput)
    assert StudyError is errors.FileError and issubclass(StudyError, BadInput)
    with pytest.raises(BadInput, match="parameter piston_mass: must be > 0 kg, got -1"):
        thesis(piston_mass=-1.0)
    with pytest.raises(ValueError):  # callers that catch ValueError keep working
        thesis(piston_mass=-1.0)


def test_a_missing_file_is_not_found_and_a_study_error(tmp_path):
    with pytest.raises(NotFound) as err:
        read_toml(tmp_path / "absent.toml", "sweep")
    assert isinstance(err.value, StudyError)
    assert str(err.value) == f"{tmp_path / 'absent.toml'}: no such sweep file"
    (tmp_path / "bad.toml").write_text("a = \n", encoding="utf-8")
    with pytest.raises(StudyError) as err:
        read_toml(tmp_path / "bad.toml")
    assert not isinstance(err.value, NotFound)
    assert str(err.value).startswith(f"{tmp_path / 'bad.toml'}: line 1: invalid TOML (")
