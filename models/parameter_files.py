"""Parameter-set files: a whole plant datasheet in TOML or JSON (value, unit, interval, source).

A file written by ``swashlab identify`` (or by hand) lists plant parameters as tables::

    [parameters.layshaft_ratio]
    value = 0.28
    unit = "-"
    interval = [0.27, 0.29]          # optional: a 95 % interval
    source = "identified from bench_bode_fit.csv (sha256 3f2a...)"

and, optionally, the model additions outside the plant (``[additions.delay_s]`` with the same
keys), which the plant models do not contain. Parameters left out keep their default
(:func:`~swashlab.models.parameters.thesis`). Every problem is one :class:`FileError` line
naming the file and the field. Read here, in ``models``, so that study, sweep and schedule files
and the CLI's ``--params FILE`` use a set without depending on the identification package.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .atomic import write_text_atomic
from .errors import FileError, MissingFile
from .parameters import PlantParameters, parameter_info, thesis

__all__ = [
    "ParameterEntry",
    "ParameterFile",
    "file_overrides",
    "parameters_from",
    "read_parameter_file",
    "render_parameter_file",
    "write_parameter_file",
]


@dataclass(frozen=True)
class ParameterEntry:
    """One datasheet line of a file: value (SI), unit, source, optional 95 % interval."""

    value: float
    unit: str
    source: str
    interval: tuple[float, float] | None = None


_KEYS = tuple(f.name for f in fields(ParameterEntry))
"""The keys a file's parameter table may have: :class:`ParameterEntry`'s fields."""


@dataclass(frozen=True)
class ParameterFile:
    """A parameter set read from a file: the plant set and the additions it also names."""

    path: str
    """The file as it was named (errors and provenance quote it)."""
    parameters: PlantParameters
    """The default set with the file's values applied."""
    entries: Mapping[str, ParameterEntry]
    """The ``[parameters.NAME]`` lines the file sets, as written."""
    additions: Mapping[str, ParameterEntry] = field(default_factory=dict)
    """The ``[additions.NAME]`` lines: identified model additions, not plant values."""
    meta: Mapping[str, str] = field(default_factory=dict)

    def overrides(self) -> dict[str, float]:
        """The values the file sets, by parameter name (for ``thesis(**overrides)``)."""
        return {name: entry.value for name, entry in self.entries.items()}


def _entry(label: str, where: str, data: Any, unit: str | None) -> ParameterEntry:
    if not isinstance(data, Mapping):
        if isinstance(data, int | float) and not isinstance(data, bool):
            data = {"value": data}
        else:
            raise FileError(label, where, f"must be a table with {', '.join(_KEYS)}")
    extra = sorted(set(data) - set(_KEYS))
    if extra:
        raise FileError(label, f"{where}.{extra[0]}", f"unknown key; expected {', '.join(_KEYS)}")
    value = data.get("value")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FileError(label, f"{where}.value", f"must be a finite number, got {value!r}")
    given_unit = data.get("unit", unit or "")
    if not isinstance(given_unit, str):
        raise FileError(label, f"{where}.unit", f"must be text, got {given_unit!r}")
    if unit is not None and given_unit != unit:
        raise FileError(label, f"{where}.unit", f"must be {unit!r} (SI), got {given_unit!r}")
    interval = data.get("interval")
    if interval is not None:
        ok = (
            isinstance(interval, list)
            and len(interval) == 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in interval)
        )
        if not ok or interval[0] > interval[1]:
            raise FileError(label, f"{where}.interval", f"must be [low, high], got {interval!r}")
        interval = (float(interval[0]), float(interval[1]))
    source = data.get("source", "")
    if not isinstance(source, str):
        raise FileError(label, f"{where}.source", f"must be text, got {source!r}")
    return ParameterEntry(float(value), given_unit, source, interval)


def read_parameter_file(path: str | Path) -> ParameterFile:
    """Read and validate a parameter-set file (``.toml`` or ``.json``)."""
    label = str(path)
    file = Path(path)
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise MissingFile(label, "", "no such parameter file") from None
    except OSError as exc:
        raise FileError(label, "", f"cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
        data = json.loads(text) if file.suffix.lower() == ".json" else tomllib.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:
        raise FileError(label, "", f"not a TOML/JSON parameter file ({exc})") from None
    if not isinstance(data, Mapping):
        raise FileError(label, "", "must be a table")
    extra = sorted(set(data) - {"meta", "parameters", "additions"})
    if extra:
        raise FileError(label, extra[0], "unknown table; expected meta, parameters, additions")
    units = {info.name: info.unit for info in parameter_info()}
    table = data.get("parameters", {})
    if not isinstance(table, Mapping):
        raise FileError(label, "parameters", "must be a table of parameter tables")
    entries: dict[str, ParameterEntry] = {}
    for name, item in table.items():
        if name not in units:
            raise FileError(label, f"parameters.{name}", "unknown plant parameter")
        entries[name] = _entry(label, f"parameters.{name}", item, units[name])
    additions_table = data.get("additions", {})
    if not isinstance(additions_table, Mapping):
        raise FileError(label, "additions", "must be a table of addition tables")
    additions = {
        name: _entry(label, f"additions.{name}", item, None)
        for name, item in additions_table.items()
    }
    try:
        params = thesis(**{n: e.value for n, e in entries.items()})
    except ValueError as exc:
        name = str(exc).split(":")[0].removeprefix("parameter ").strip()
        raise FileError(label, f"parameters.{name}", str(exc).partition(": ")[2]) from None
    meta = data.get("meta", {})
    if not isinstance(meta, Mapping):
        raise FileError(label, "meta", "must be a table")
    return ParameterFile(label, params, entries, additions, {k: str(v) for k, v in meta.items()})


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def _toml_table(name: str, entry: ParameterEntry) -> list[str]:
    lines = [
        f"[{name}]",
        f"value = {_toml_value(entry.value)}",
        f"unit = {_toml_value(entry.unit)}",
    ]
    if entry.interval is not None:
        lines.append(f"interval = {_toml_value(entry.interval)}")
    lines += [f"source = {_toml_value(entry.source)}", ""]
    return lines


def render_parameter_file(
    params: PlantParameters,
    sources: Mapping[str, ParameterEntry],
    additions: Mapping[str, ParameterEntry] | None = None,
    meta: Mapping[str, str] | None = None,
) -> str:
    """The TOML text of a full datasheet: every plant value, ``sources`` overriding the
    default unit/source lines (identified values carry their interval)."""
    lines = ["# swashlab parameter set (read with --params FILE or [model] parameters = FILE)", ""]
    if meta:
        lines.append("[meta]")
        lines += [f"{k} = {_toml_value(str(v))}" for k, v in meta.items()]
        lines.append("")
    for info in parameter_info():
        entry = sources.get(info.name) or ParameterEntry(
            getattr(params, info.name), info.unit, info.source
        )
        entry = ParameterEntry(getattr(params, info.name), info.unit, entry.source, entry.interval)
        lines += _toml_table(f"parameters.{info.name}", entry)
    for name, entry in (additions or {}).items():
        lines += _toml_table(f"additions.{name}", entry)
    return "\n".join(lines)


def write_parameter_file(path: Path, text: str) -> None:
    """Write rendered datasheet text atomically (temporary file, then rename)."""
    write_text_atomic(path, text)


def parameters_from(value: str | Path | None, base_dir: Path | None = None) -> PlantParameters:
    """The plant set of a file path (relative to ``base_dir``), or the default for None."""
    if value is None:
        return thesis()
    path = Path(value)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return read_parameter_file(path).parameters


def file_overrides(
    path: str | Path,
    base_dir: Path | None = None,
    *,
    exclude: tuple[str, ...] = (),
    kind: str | None = None,
) -> dict[str, float]:
    """The plant values a parameter file sets that differ from :func:`thesis` (for
    ``thesis(**overrides)``), leaving out ``exclude`` (e.g. a study's design variables, which
    win over the file) and, given a model ``kind``, the values that kind does not read (a
    datasheet lists every parameter; only ``--param`` overrides are refused for that)."""
    from .reads import parameters_read

    file = Path(path)
    if base_dir is not None and not file.is_absolute():
        file = base_dir / file
    defaults = thesis()
    read = parameters_read(kind) if kind is not None else None  # type: ignore[arg-type]
    return {
        name: value
        for name, value in read_parameter_file(file).overrides().items()
        if name not in exclude
        and value != getattr(defaults, name)
        and (read is None or name in read)
    }
