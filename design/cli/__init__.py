"""The ``swashlab`` command line: ``swashlab model ...``, ``swashlab kinematics ...``.

Every command prints a readable table, or JSON with ``--json``. Bad input (an unknown parameter,
a non-positive mass, NaN) ends with one line on stderr naming what is wrong and exit code 2;
nothing is printed on stdout then.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from swashlab.design.cli import (
    certify,
    evaluate,
    gaintable,
    kinematics,
    model,
    strategies,
    study,
    sweep,
)

__all__ = ["main"]

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        raise UsageError(message)


class UsageError(ValueError):
    """Bad command-line input."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="swashlab", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    model.register(sub)
    kinematics.register(sub)
    evaluate.register(sub)
    strategies.register(sub)
    study.register(sub)
    sweep.register(sub)
    certify.register(sub)
    gaintable.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe raises here, inside the handler below
        return code
    except (UsageError, ValueError) as exc:
        print(f"swashlab: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("swashlab: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `swashlab ... | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
