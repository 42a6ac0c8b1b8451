"""Command-line numbers checked against their physical range while the line is parsed.

Every command takes its numbers through :func:`ranged`, so a flag out of its range (one of
:data:`swashlab.design.limits.RANGES`, or the stroke of
:func:`~swashlab.design.limits.stroke_range`) is one line naming the flag and the range, before
any model is built or file written.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from swashlab.design.limits import RANGES, Range
from swashlab.models.errors import BadInput

__all__ = ["add_at_argument", "add_number", "ranged"]


def ranged(what: str | Range, flag: str, *, integer: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: the text as a float (an int with ``integer``) inside ``what``
    (a key of :data:`~swashlab.design.limits.RANGES`, or a :class:`Range`)."""
    bounds = RANGES[what] if isinstance(what, str) else what

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        try:
            return bounds.check(flag, value)
        except BadInput as exc:  # argparse puts "argument FLAG: " in front
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{flag}: ")) from None

    parse.__name__ = "integer" if integer else "number"
    return parse


def add_number(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    flag: str,
    what: str | Range,
    help: str,
    *,
    default: float | None = None,
    integer: bool = False,
    metavar: str | None = None,
) -> None:
    """Add the number ``flag``, checked against ``what`` (see :func:`ranged`) when parsed."""
    kind = ranged(what, flag, integer=integer)
    parser.add_argument(flag, type=kind, default=default, metavar=metavar, help=help)


def add_at_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """``--at VALUE``: a scheduling value to interpolate a gain table's design at (finite)."""
    add_number(parser, "--at", "value", help, metavar="VALUE")
