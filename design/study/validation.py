"""Validation helpers shared by the study and sweep file schemas (:mod:`.schema`,
:mod:`swashlab.design.robustness.sweep.schema`).

Both files report every problem as one line ``<file>: <dotted.field>: <problem>``; these are
the pieces that build it: an error a validator raises with its own sub-location
(:class:`FieldIssue`), the short messages for pydantic's error kinds (:func:`error_message`),
the validation of a file's top table that turns the first one into that line
(:func:`validate_file`), and which ``[structure]`` setting each controller parameter needs
(:data:`PARAMETER_NEEDS`).

>>> dotted(("variables", 0, "low"))
'variables[0].low'
>>> unknown_choice("sobl", ("grid", "sobol"))
"unknown 'sobl'; expected one of grid, sobol"
"""

from __future__ import annotations

import difflib
import re
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from swashlab.design.limits import LIMITS, MAX_MESSAGE_CHARS
from swashlab.design.loop.controller import ControllerStructure
from swashlab.models.errors import BadInput, FileError

__all__ = [
    "NEEDS_SCA",
    "PARAMETER_NEEDS",
    "FieldIssue",
    "bounded",
    "dotted",
    "error_message",
    "parameter_message",
    "short",
    "table_at",
    "table_keys",
    "unknown_choice",
    "validate_file",
]

Loc = tuple[str | int, ...]
Table = TypeVar("Table", bound=BaseModel)

NEEDS_SCA = "an SCA (structure.sca, rotor_velocity_feedback or pressure_feedback)"
"""What a parameter or metric of the SCA actuator needs in ``[structure]``."""
_NEEDS_SERVO = "a servo (structure.feedback_actuator = servo, stability_input, or an SCA)"

PARAMETER_NEEDS: dict[str, tuple[Callable[[ControllerStructure], bool], str]] = {
    "sca_kp": (lambda s: s.sca != "none", "structure.sca = P, PI or PID"),
    "sca_ki": (lambda s: s.sca in ("PI", "PID"), "structure.sca = PI or PID"),
    "sca_kd": (lambda s: s.sca == "PID", "structure.sca = PID"),
    "derivative_filter_time": (lambda s: s.sca == "PID", "structure.sca = PID"),
    "f2_f1": (
        lambda s: s.feedback_actuator != "none",
        "structure.feedback_actuator = servo or ideal",
    ),
    "rotor_velocity_gain": (
        lambda s: s.rotor_velocity_feedback,
        "structure.rotor_velocity_feedback = true",
    ),
    "pressure_feedback_gain": (lambda s: s.pressure_feedback, "structure.pressure_feedback = true"),
    "pressure_filter_time": (lambda s: s.pressure_feedback, "structure.pressure_feedback = true"),
    "prefilter_frequency_hz": (lambda s: s.prefilter, "structure.prefilter = true"),
    "prefilter_damping": (lambda s: s.prefilter, "structure.prefilter = true"),
    "sca_linkage_ratio": (lambda s: s.has_sca_actuator, NEEDS_SCA),
    "stability_linkage_ratio": (lambda s: s.stability_input, "structure.stability_input = true"),
    "servo_natural_frequency": (
        lambda s: s.feedback_actuator == "servo" or s.stability_input or s.has_sca_actuator,
        _NEEDS_SERVO,
    ),
    "servo_damping_ratio": (
        lambda s: s.feedback_actuator == "servo" or s.stability_input or s.has_sca_actuator,
        _NEEDS_SERVO,
    ),
}
"""Controller parameter -> (does this structure use it?, the ``[structure]`` setting it needs).

A value the structure ignores is an error, not a silent no-op: the block it acts through is
absent."""


class FieldIssue(BadInput):
    """Raised inside validators: ``loc`` is appended to where pydantic reports the error."""

    def __init__(self, loc: Loc, message: str) -> None:
        super().__init__(message)
        self.loc = loc


def unknown_choice(value: Any, choices: tuple[str, ...] | list[str], what: str = "") -> str:
    """``unknown 'X'``: the choices when they are few, else the closest one if any."""
    text = f"unknown {what}{value!r}"
    close = difflib.get_close_matches(str(value), choices, n=1) if isinstance(value, str) else []
    if close and len(choices) > 8:
        return f"{text}; did you mean {close[0]!r}?"
    return f"{text}; expected one of {', '.join(choices)}"


def parameter_message(exc: ValueError) -> tuple[str, str]:
    """Split ``parameter NAME: problem`` (models' ValueErrors) into (NAME, problem)."""
    match = re.fullmatch(r"parameter (\S+): (.*)", str(exc), flags=re.S)
    return (match[1], match[2]) if match else ("", str(exc))


def dotted(loc: Loc) -> str:
    """A pydantic location as the file's field path: ``constraints[2].max``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def short(value: Any) -> str:
    """``repr(value)``, cut to 40 characters for a one-line message."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def error_message(error: Mapping[str, Any]) -> tuple[Loc, str]:
    """(loc, short message) of one pydantic error, without knowing the schema's tables.

    ``missing`` and ``extra_forbidden`` get the bare "missing" / "unknown key"; a schema that
    can name the required table or the expected keys handles those two kinds before calling.
    """
    loc, kind, value = tuple(error["loc"]), error["type"], error.get("input")
    ctx = error.get("ctx") or {}
    if kind == "value_error":
        exc = ctx.get("error")
        return (loc + exc.loc if isinstance(exc, FieldIssue) else loc), str(exc)
    if kind == "missing":
        return loc, "missing"
    if kind == "extra_forbidden":
        return loc, "unknown key"
    if kind == "literal_error":
        return loc, unknown_choice(value, re.findall(r"'([^']*)'", ctx.get("expected", "")))
    simple = {
        "int_type": "must be an integer",
        "float_type": "must be a number",
        "bool_type": "must be true or false",
        "string_type": "must be a string",
        "finite_number": "must be a finite number",
        "model_type": "must be a table",
        "dict_type": "must be a table",
        "tuple_type": f"must be an array of tables ([[{loc[-1] if loc else ''}]])",
        "list_type": "must be an array",
    }
    if kind in simple:
        return loc, f"{simple[kind]}, got {short(value)}"
    if kind == "too_long":
        return loc, f"at most {ctx['max_length']} entries, got {ctx['actual_length']}"
    if kind in ("less_than_equal", "less_than"):
        bound = ctx["le"] if kind == "less_than_equal" else ctx["lt"]
        limit = LIMITS.get(str(loc[-1]).removeprefix("quick_")) if loc else None
        why = f" ({limit.reason})" if limit is not None and limit.value == bound else ""
        word = "at most" if kind == "less_than_equal" else "below"
        return loc, f"{word} {bound}{why}, got {short(value)}"
    if kind in ("greater_than_equal", "greater_than"):
        op, bound = (">=", ctx["ge"]) if kind == "greater_than_equal" else (">", ctx["gt"])
        return loc, f"must be {op} {bound}, got {short(value)}"
    message = str(error["msg"])
    return loc, message[:1].lower() + message[1:]


def table_keys(cls: type[BaseModel]) -> list[str]:
    """The keys a table accepts, as written in the file (aliases where they exist)."""
    return [f.alias or n for n, f in cls.model_fields.items()]


def table_at(root: type[BaseModel], loc: Loc) -> type[BaseModel] | None:
    """The table model that ``loc`` (a pydantic error location) points into, if any."""
    cls: type[BaseModel] | None = root
    for part in loc:
        if isinstance(part, int) or cls is None:
            continue
        fields = {(f.alias or n): f for n, f in cls.model_fields.items()}
        if part not in fields:
            return None
        cls = _table_in(fields[part].annotation)
    return cls


def _table_in(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _table_in(arg)
        if found is not None:
            return found
    return None


def validate_file(
    model: type[Table],
    data: Any,
    source: str,
    what: str,
    human: Callable[[Mapping[str, Any]], tuple[Loc, str]] = error_message,
) -> Table:
    """``data`` (a file's parsed top table) validated as ``model``; the first problem is one
    :class:`FileError` naming ``source`` and the field (``human`` words pydantic's errors)."""
    if not isinstance(data, Mapping):
        raise FileError(source, "", f"a {what} must be a table, got {short(data)}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        errors = exc.errors()
        loc, message = human(errors[0])
        raise FileError(source, dotted(loc), bounded(_typo(model, errors, message))) from None


def _typo(model: type[BaseModel], errors: list, message: str) -> str:
    """``message`` of the first error, with the unknown key that misspells a key named:
    ``missing; unknown key 'hihg' there: did you mean 'high'?`` for a missing key, and
    ``unknown key 'nme'; did you mean 'name'?`` for an unknown one."""
    first = errors[0]
    loc, parent = tuple(first["loc"]), tuple(first["loc"][:-1])
    if not loc or not isinstance(loc[-1], str):
        return message
    if first["type"] == "missing":
        unknown = [
            e["loc"][-1]
            for e in errors
            if e["type"] == "extra_forbidden" and tuple(e["loc"][:-1]) == parent
        ]
        for name in unknown:
            if difflib.get_close_matches(str(name), [loc[-1]], n=1, cutoff=0.6):
                return f"{message}; unknown key {name!r} there: did you mean {loc[-1]!r}?"
    if first["type"] == "extra_forbidden":
        table = table_at(model, parent)
        keys = table_keys(table) if table is not None else []
        close = difflib.get_close_matches(loc[-1], keys, n=1, cutoff=0.6)
        if close:
            return f"unknown key {loc[-1]!r}; did you mean {close[0]!r}?"
    return message


def bounded(message: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``message`` on one line, cut to ``limit`` characters (a long value is summarised)."""
    text = " ".join(message.split())
    if len(text) <= limit:
        return text
    return text[: limit - 30].rstrip() + f"... ({len(text)} characters)"
