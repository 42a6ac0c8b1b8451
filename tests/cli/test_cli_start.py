"""Issue 14, finding 6: a command line that starts fast and explains every argument."""

import argparse
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from swashlab.design.cli import ALIASES, COMMANDS, build_parser

SWASHLAB = Path(sys.executable).parent / "swashlab"
HEAVY = {"casadi", "optuna", "matplotlib", "cvxpy", "pyarrow", "numpy", "scipy"}


def _actions(parser: argparse.ArgumentParser, path: tuple[str, ...]):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield path, action
            for name, child in action.choices.items():
                yield from _actions(child, (*path, name))
        else:
            yield path, action


def test_every_argument_of_every_command_has_help():
    missing = [
        f"{' '.join(path)} {action.option_strings or action.dest}"
        for path, action in _actions(build_parser(), ("swashlab",))
        if not action.help or action.help == argparse.SUPPRESS
    ]
    assert missing == []


def test_the_listed_commands_are_the_registered_ones_with_the_same_help():
    full = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    registered = {c.dest: c.help for c in full._choices_actions}
    listed = {name: text for commands in COMMANDS.values() for name, text in commands.items()}
    assert listed == registered
    assert list(listed) == list(registered)  # the same order in `swashlab --help`
    aliases = {c.dest: c.metavar for c in full._choices_actions if c.metavar != c.dest}
    assert aliases == {n: f"{n} ({', '.join(a)})" for n, a in ALIASES.items()}


def _imports(*args: str) -> set[str]:
    code = "import sys; from swashlab.design.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return set(re.findall(r"\|\s+(\w+)\s*$", proc.stderr, flags=re.M))


@pytest.mark.parametrize("args", [("--help",), ("--version",)])
def test_help_and_version_load_no_heavy_package(args):
    assert _imports(*args) & HEAVY == set()


def test_model_show_loads_only_what_the_model_needs():
    loaded = _imports("model", "show", "2mass")
    assert {"casadi", "numpy"} <= loaded
    assert loaded & {"optuna", "matplotlib", "cvxpy", "pyarrow"} == set()


def test_a_command_alias_runs_its_command():
    proc = subprocess.run(
        [str(SWASHLAB), "evaluate-table", "--help"], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0 and "--at" in proc.stdout


def test_version_prints_the_installed_version():
    proc = subprocess.run([str(SWASHLAB), "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == f"swashlab {version('swashlab')}\n"
