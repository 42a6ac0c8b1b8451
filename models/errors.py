"""The errors swashlab reports to its user: one base class, three kinds.

Everything a user can cause (a bad value or file, a resumed run whose problem changed, a file
that is not there) raises a :class:`SwashlabError`; the command line prints its message as one
line and exits with code 2. Any other exception is a bug in swashlab and shows its traceback.
``models`` defines them (it imports nothing from ``design``); ``swashlab.design`` re-exports them.

>>> str(FileError("study.toml", "variables[0].low", "must be below high"))
'study.toml: variables[0].low: must be below high'
>>> isinstance(MissingFile("sweep.toml", "", "no such sweep file"), NotFound | BadInput)
True
"""

from __future__ import annotations

__all__ = [
    "BadInput",
    "FileError",
    "FilePlanChanged",
    "MissingFile",
    "NotFound",
    "OutputExists",
    "PlanChanged",
    "SwashlabError",
]


class SwashlabError(Exception):
    """An error of the user's input or setting, reported as one line (CLI exit code 2)."""


class BadInput(SwashlabError, ValueError):
    """A value, option or file content is invalid. A :class:`ValueError` too, for callers."""


class PlanChanged(SwashlabError):
    """Resuming a run (study, sweep, gain table) whose stored work was made for another problem."""


class NotFound(SwashlabError):
    """A file, record or result the user named does not exist."""


class FileError(BadInput):
    """A problem in a user's file, one line: ``<file>: <dotted.field>: <problem>``.

    ``field`` may be empty (the file as a whole); ``problem``'s whitespace is collapsed so that
    the message stays on one line.
    """

    def __init__(self, file: str, field: str, problem: str) -> None:
        self.file, self.field = file, field
        self.problem = " ".join(problem.split())
        where = f"{file}: {field}: " if field else f"{file}: "
        super().__init__(where + self.problem)


class MissingFile(FileError, NotFound):
    """A user's file that does not exist (a :class:`FileError` and a :class:`NotFound`)."""


class FilePlanChanged(FileError, PlanChanged):
    """A file's stored results belong to another plan (a :class:`FileError` naming the field)."""


class OutputExists(BadInput, FileExistsError):
    """An output path the user named holds something swashlab must not replace."""
