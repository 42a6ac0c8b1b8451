"""Files in and out, the base layer of design: JSON with non-finite numbers spelled out, the
atomic writers (:mod:`swashlab.models.atomic`'s, one for the whole package, and JSON and
figures on top), and the TOML reader of the user's study, sweep and schedule files (every
problem one :class:`FileError` line).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from swashlab.design.limits import MAX_FILE_BYTES, MAX_NESTING
from swashlab.models.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from swashlab.models.errors import FileError, MissingFile

__all__ = [
    "atomic_path",
    "from_jsonable",
    "nesting",
    "read_toml",
    "save_figure_atomic",
    "to_jsonable",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]


def to_jsonable(value: Any) -> Any:
    """numpy and non-finite floats to plain JSON (inf/nan as strings, as JSON has none)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, complex):
        return {"re": to_jsonable(value.real), "im": to_jsonable(value.imag)}
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def from_jsonable(value: Any) -> Any:
    """The inverse of :func:`to_jsonable` for floats: "nan", "inf", "-inf" back to numbers."""
    if isinstance(value, dict):
        return {k: from_jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_jsonable(v) for v in value]
    if value in ("nan", "inf", "-inf"):
        return float(value)
    return value


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (non-finite numbers spelled out)."""
    write_text_atomic(path, json.dumps(to_jsonable(data), indent=2) + "\n")


def save_figure_atomic(fig: Any, path: Path, *, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        with atomic_path(path, suffix=path.suffix) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path


_TOKEN = re.compile(
    r'"""(?:\\.|[^\\])*?"""|\'\'\'.*?\'\'\'|"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]',
    re.S,
)


def nesting(text: str) -> tuple[int, int]:
    """(deepest nesting of TOML or JSON brackets outside strings and comments, its line).

    Checked before parsing: a parser recurses per level, so 100 000 levels would exhaust it.
    """
    depth = deepest = 0
    at = 0
    for match in _TOKEN.finditer(text):
        token = match[0]
        if token in "[{":
            depth += 1
            if depth > deepest:
                deepest, at = depth, match.start()
        elif token in "]}":
            depth = max(0, depth - 1)
    return deepest, text.count("\n", 0, at) + 1


def read_toml(path: str | Path, what: str = "study") -> tuple[dict, bytes]:
    """(data, raw bytes) of a TOML file; every problem is one :class:`FileError` line.

    Shared by study, sweep and schedule files; ``what`` names the kind of file in messages.
    """
    label = str(path)
    file = Path(path)
    try:
        size = file.stat().st_size
        if file.is_file() and size > MAX_FILE_BYTES:
            raise FileError(
                label, "", f"{size} bytes; a {what} file may be at most {MAX_FILE_BYTES} bytes"
            )
        raw = file.read_bytes()
    except FileNotFoundError:
        raise MissingFile(label, "", f"no such {what} file") from None
    except IsADirectoryError:
        raise FileError(label, "", f"is a directory, not a {what} file") from None
    except OSError as exc:
        raise FileError(label, "", f"cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise FileError(label, "", f"not UTF-8 text (byte {exc.start})") from None
    depth, line = nesting(text)
    if depth > MAX_NESTING:
        raise FileError(
            label, f"line {line}", f"arrays or tables nested more than {MAX_NESTING} deep"
        )
    try:
        return tomllib.loads(text), raw
    except RecursionError:
        raise FileError(label, "", f"nested more than {MAX_NESTING} deep") from None
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        match = re.search(r" \(at line (\d+), column (\d+)\)$", message)
        if match:
            line, detail = match[1], f"{message[: match.start()]}, column {match[2]}"
        else:
            line = str(max(1, text.count("\n") + (not text.endswith("\n"))))
            detail = message.replace(" (at end of document)", " at end of file")
        problem = f"invalid TOML ({detail[:1].lower()}{detail[1:]})"
        raise FileError(label, f"line {line}", problem) from None
