"""The ``swashlab`` command line, one module per command: ``model``, ``kinematics``, ``evaluate``,
``strategies``, ``study``, ``sweep``, ``certify``, ``table``, ``export``, ``import`` and
``identify``.

Every command prints a readable table, or JSON with ``--json``. A user's error (a
:class:`~swashlab.models.errors.SwashlabError`: an unknown parameter, a non-positive mass, a
missing file, a resumed run whose problem changed) ends with one line on stderr naming what is
wrong and exit code 2; nothing is printed on stdout then. Any other exception is a bug in
swashlab: its traceback goes to stderr and the exit code is 1.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from swashlab.models.errors import BadInput, SwashlabError

__all__ = ["main"]

DESCRIPTION = (
    "Design the control of a helicopter swashplate's flight-control actuators: inspect the "
    "plant models (model), convert pilot inputs to actuator displacements (kinematics), "
    "measure one design (evaluate) or the thesis's strategies (strategies), optimise a study "
    "file and report it (study), check a design over plant-parameter ranges by sampling "
    "(sweep) or by a Lyapunov certificate (certify), build, export and re-evaluate gain tables "
    "(table, export, import), replay the thesis's bench tests on the nonlinear rig (bench), "
    "check a design in the time domain on that rig (verify), and fit plant parameters to bench "
    "measurements (identify)."
)
"""The top-level help text: every command in plain words."""

EXIT_BAD_INPUT = 2
"""A :class:`SwashlabError`: the user's input, files or plan."""
EXIT_INTERNAL = 1
"""Any other exception: a bug in swashlab (the traceback is printed)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        raise UsageError(message)


class UsageError(BadInput):
    """Bad command-line input."""


COMMANDS: dict[str, dict[str, str]] = {
    "model": {"model": "inspect the plant models"},
    "kinematics": {
        "kinematics": "FCA displacements and swashplate angles from pilot inputs, or angles "
        "from FCAs"
    },
    "evaluate": {"evaluate": "all metrics of one design"},
    "strategies": {"strategies": "thesis table 4.1: f2/f1 strategies x P/PI SCA"},
    "study": {"study": "run, show and report optimisation studies"},
    "sweep": {"sweep": "robustness sweep of a design over plant-parameter ranges"},
    "certify": {
        "certify": "common quadratic Lyapunov function over a parameter box (SDP), checked by "
        "sampling"
    },
    "gaintable": {
        "table": "gain tables: a study optimised per operating point",
        "export": "write a gain table as CSV, JSON or MATLAB .mat",
        "import": "re-evaluate a gain table (CSV, JSON or MAT), or its interpolated design --at",
    },
    "bench": {"bench": "replay the thesis's bench tests on the nonlinear rig"},
    "verify": {"verify": "check a design on the nonlinear rig (three FCAs, one pump)"},
    "identify": {"identify": "identify plant parameters from bench Bode points or time logs"},
}
"""Command module -> the commands it registers and their one-line help, in help order. Only the
module of the command being run is imported (CasADi, Optuna, matplotlib, cvxpy and pyarrow load
with the commands that need them); the others are listed from this table."""


ALIASES: dict[str, tuple[str, ...]] = {"import": ("evaluate-table",)}
"""Other names a command answers to (as its module registers them)."""


class _Version(argparse.Action):
    """``--version``: the installed distribution's version (read only when asked)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print swashlab's version and exit")

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from importlib.metadata import version

        print(f"swashlab {version('swashlab')}")
        parser.exit()


def build_parser(command: str | None = "*") -> argparse.ArgumentParser:
    """The ``swashlab`` parser: every command registered (``"*"``), or only the module of
    ``command`` (none for ``None``) and the others listed by name and help."""
    parser = _Parser(prog="swashlab", description=DESCRIPTION)
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        parser_class=_Parser,
        help="what to do; `swashlab COMMAND --help` lists its arguments",
    )
    wanted = next((n for n, names in ALIASES.items() if command in names), command)
    for module, commands in COMMANDS.items():
        if wanted == "*" or wanted in commands:
            importlib.import_module(f"swashlab.design.cli.{module}").register(sub)
        else:
            for name, text in commands.items():
                sub.add_parser(name, aliases=list(ALIASES.get(name, ())), help=text)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The command word of a command line (its first argument that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _one_line(message: str) -> str:
    """A user's error as one bounded line (:data:`~swashlab.design.limits.MAX_LINE_CHARS`):
    a value or matrix that slipped into a message is cut, not dumped."""
    from swashlab.design.limits import MAX_LINE_CHARS

    text = " ".join(message.split())
    if len(text) <= MAX_LINE_CHARS:
        return text
    return text[: MAX_LINE_CHARS - 30].rstrip() + f"... ({len(text)} characters)"


SINGLE_THREAD_BLAS = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "BLIS_NUM_THREADS": "1"}
"""What a CLI process starts its BLAS with, unless the user set a thread count
(:func:`~swashlab.design.analysis.threads.user_fixed`'s variables, ``OMP_NUM_THREADS`` included).
Every command does small-matrix work (n ≤ 20), where BLAS threads only cost; the cores go to
swashlab's own pools (``--threads``, ``--workers``), whose processes inherit the setting."""


def _single_thread_blas() -> None:
    """Set :data:`SINGLE_THREAD_BLAS` before numpy loads a BLAS (too late once it has: the
    scoped :func:`~swashlab.design.analysis.threads.one_blas_thread` then does the work)."""
    if "numpy" in sys.modules:
        return
    from swashlab.design.analysis.threads import user_fixed  # light: no numpy

    if any(user_fixed(api) for api in ("openblas", "mkl", "blis", "flexiblas")):
        return
    os.environ.update(SINGLE_THREAD_BLAS)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command line (``sys.argv[1:]`` by default) and return its exit code."""
    _single_thread_blas()
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command(argv))
    try:
        args = parser.parse_args(argv)
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe raises here, inside the handler below
        return code
    except SwashlabError as exc:
        print(f"swashlab: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("swashlab: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `swashlab ... | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception:
        traceback.print_exc()
        print("swashlab: internal error (a bug in swashlab, not in your input)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
