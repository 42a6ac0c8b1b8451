"""Argument blocks several commands share, light to import (no model, no solver): the one
``--param``/``--params`` block of every command that builds a plant, ``--no-progress`` and a
choice flag."""

from __future__ import annotations

import argparse

__all__ = ["PARAMS_HELP", "add_choice", "add_no_progress", "add_parameter_set"]

PARAMS_HELP = "a parameter-set file (TOML/JSON, e.g. from `swashlab identify`)"
"""The ``--params FILE`` help every command shares (each adds what wins over the file)."""


def add_parameter_set(
    parser: argparse.ArgumentParser, *, param: bool = True, wins: str = "--param wins"
) -> None:
    """The one ``--param NAME=VALUE`` (repeatable; left out with ``param=False``) and
    ``--params FILE`` block of every command that builds a plant; ``wins`` says what is set
    over the file's values."""
    if param:
        parser.add_argument(
            "--param",
            action="append",
            default=[],
            metavar="NAME=VALUE",
            help="override a plant parameter (see `swashlab model show`)",
        )
    parser.add_argument("--params", default=None, metavar="FILE", help=f"{PARAMS_HELP}; {wins}")


def add_choice(
    parser: argparse.ArgumentParser, flag: str, choices: tuple[str, ...], help: str
) -> None:
    """A flag taking one of ``choices``, the first the default (named in the help)."""
    parser.add_argument(
        flag, choices=choices, default=choices[0], help=f"{help} (default {choices[0]})"
    )


def add_no_progress(parser: argparse.ArgumentParser, shown: str) -> None:
    """``--no-progress``: no time-stamped progress lines on stderr (they show ``shown``)."""
    parser.add_argument(
        "--no-progress", action="store_true", help=f"no progress lines on stderr ({shown})"
    )
