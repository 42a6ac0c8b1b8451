"""Bench data for identification: Bode points and time-series logs, validated on reading.

Every column name carries its unit (``frequency_hz``, ``x_p_mm``); values are converted to SI
here. Any problem — a missing column, a unit that cannot be read, NaN, a negative or repeated
frequency, a time column that does not increase — is one :class:`FileError` line naming the
file and the field (column and row). ``docs/identify-format.md`` is the reference.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swashlab.models.errors import FileError, MissingFile

__all__ = ["BodeData", "TimeLog", "file_sha256", "read_bode", "read_time_log"]

_FREQUENCY = {"hz": 1.0, "rad_s": 1.0 / (2.0 * math.pi)}  # -> Hz
_AMPLITUDE = {"db": None, "ratio": None}
_PHASE = {"deg": 1.0, "rad": 180.0 / math.pi}  # -> degrees
_TIME = {"s": 1.0, "ms": 1e-3}
_LENGTH = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_PRESSURE = {"pa": 1.0, "kpa": 1e3, "mpa": 1e6, "bar": 1e5}
_FORCE = {"n": 1.0, "kn": 1e3}


@dataclass(frozen=True)
class BodeData:
    """Measured frequency-response points of x_p/x_i (amplitude relative to the steady-state
    gain b/a, phase lag positive when the output lags), in file order."""

    path: str
    sha256: str
    names: tuple[str, ...]
    frequency_hz: np.ndarray
    amplitude_db: np.ndarray
    phase_lag_deg: np.ndarray
    amplitude_std_db: np.ndarray | None = None
    phase_std_deg: np.ndarray | None = None
    pilot_amplitude_m: np.ndarray | None = None
    static_load_n: np.ndarray | None = None
    dynamic_load_n: np.ndarray | None = None

    def select(self, names: Sequence[str], label: str, where: str) -> np.ndarray:
        """Row indices of the named tests; an unknown name is a :class:`FileError`."""
        rows = []
        for k, name in enumerate(names):
            if name not in self.names:
                raise FileError(
                    label,
                    f"{where}[{k}]",
                    f"no test {name!r} in {self.path}; have " + ", ".join(self.names),
                )
            rows.append(self.names.index(name))
        return np.array(rows, dtype=int)


@dataclass(frozen=True)
class TimeLog:
    """A measured time series in SI units: t [s], x_i and x_p [m], optional P_A, P_B [Pa] and
    F_ext [N]."""

    path: str
    sha256: str
    t_s: np.ndarray
    x_i_m: np.ndarray
    x_p_m: np.ndarray
    extra: Mapping[str, np.ndarray]


def file_sha256(raw: bytes) -> str:
    return hashlib.sha256(raw).hexdigest()


def _read_bytes(path: str | Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise MissingFile(str(path), "", f"no such {what} file") from None
    except IsADirectoryError:
        raise FileError(str(path), "", f"is a directory, not a {what} file") from None
    except OSError as exc:
        raise FileError(str(path), "", f"cannot read ({exc.strerror})") from None


def _csv_columns(label: str, raw: bytes) -> dict[str, list[str]]:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileError(label, "", f"not UTF-8 text (byte {exc.start})") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    if not lines:
        raise FileError(label, "", "no header row")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    duplicate = next((h for h in header if header.count(h) > 1), None)
    if duplicate:
        raise FileError(label, duplicate, "column appears twice")
    columns: dict[str, list[str]] = {h: [] for h in header}
    for k, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise FileError(label, f"row {k}", f"{len(row)} values for {len(header)} columns")
        for h, cell in zip(header, row, strict=True):
            columns[h].append(cell.strip())
    return columns


def _parquet_columns(label: str, raw: bytes) -> dict[str, list]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(pa.BufferReader(raw))
    except Exception as exc:  # pyarrow raises several kinds for a damaged file
        raise FileError(label, "", f"not a Parquet file ({exc})") from None
    return {name: table.column(name).to_pylist() for name in table.column_names}


def _unit_column(
    label: str,
    columns: Mapping[str, Sequence],
    quantity: str,
    units: Mapping[str, object],
    *,
    required: bool,
) -> tuple[str, str] | None:
    """(column, unit) of ``quantity``: the column named ``quantity_<unit>``."""
    found = [c for c in columns if c.lower().startswith(quantity.lower() + "_")]
    if not found:
        if quantity in columns:
            raise FileError(
                label,
                quantity,
                "no unit in the column name; write "
                + " or ".join(f"{quantity}_{u}" for u in units),
            )
        if required:
            raise FileError(label, f"{quantity}_{next(iter(units))}", "missing column")
        return None
    column = found[0]
    unit = column[len(quantity) + 1 :].lower()
    if unit not in units:
        raise FileError(
            label,
            column,
            f"unit {unit!r} cannot be read; expected "
            + " or ".join(f"{quantity}_{u}" for u in units),
        )
    return column, unit


def _numbers(label: str, column: str, values: Sequence) -> np.ndarray:
    out = np.empty(len(values))
    for k, cell in enumerate(values, start=1):
        try:
            value = float(cell)
        except (TypeError, ValueError):
            raise FileError(label, f"{column} (row {k})", f"{cell!r} is not a number") from None
        if not math.isfinite(value):
            raise FileError(label, f"{column} (row {k})", f"must be finite, got {cell}")
        out[k - 1] = value
    return out


def read_bode(path: str | Path) -> BodeData:
    """Read Bode points (CSV): ``test`` (optional), ``frequency_hz``, ``amplitude_db``,
    ``phase_lag_deg``, optional ``amplitude_std_db``, ``phase_std_deg``, ``pilot_amplitude_m``,
    ``static_load_n``, ``dynamic_load_n`` (units as the suffix says; see the format doc)."""
    label = str(path)
    raw = _read_bytes(path, "Bode data")
    columns = _csv_columns(label, raw)
    known = {"test"}
    spec = {
        "frequency": (_FREQUENCY, True),
        "amplitude": (_AMPLITUDE, True),
        "phase_lag": (_PHASE, True),
        "amplitude_std": ({"db": None}, False),
        "phase_std": (_PHASE, False),
        "pilot_amplitude": (_LENGTH, False),
        "static_load": (_FORCE, False),
        "dynamic_load": (_FORCE, False),
    }
    found: dict[str, tuple[str, str]] = {}
    for quantity in sorted(spec, key=len, reverse=True):  # amplitude_std before amplitude
        units, required = spec[quantity]
        rest = {c: v for c, v in columns.items() if c not in {f[0] for f in found.values()}}
        hit = _unit_column(label, rest, quantity, units, required=required)
        if hit:
            found[quantity] = hit
            known.add(hit[0])
    unknown = sorted(set(columns) - known)
    if unknown:
        raise FileError(label, unknown[0], "unknown column; see docs/identify-format.md")
    n = len(next(iter(columns.values())))
    if n == 0:
        raise FileError(label, "", "no data rows")

    def values(quantity: str) -> np.ndarray | None:
        if quantity not in found:
            return None
        column, unit = found[quantity]
        v = _numbers(label, column, columns[column])
        factor = spec[quantity][0][unit]
        if quantity == "amplitude" and unit == "ratio":
            if np.any(v <= 0):
                k = int(np.argmax(v <= 0)) + 1
                raise FileError(label, f"{column} (row {k})", f"must be > 0, got {v[k - 1]}")
            return 20.0 * np.log10(v)
        return v if factor is None else v * float(factor)

    f = values("frequency")
    fcol = found["frequency"][0]
    for k, value in enumerate(f, start=1):
        if value <= 0:
            raise FileError(label, f"{fcol} (row {k})", f"must be > 0, got {value:g}")
        first = int(np.argmax(f == value)) + 1
        if first < k:
            raise FileError(label, f"{fcol} (row {k})", f"repeats row {first} ({value:g})")
    for quantity in ("amplitude_std", "phase_std"):
        v = values(quantity)
        if v is not None and np.any(v <= 0):
            k = int(np.argmax(v <= 0)) + 1
            raise FileError(label, f"{found[quantity][0]} (row {k})", "must be > 0")
    names = tuple(columns.get("test", [f"row{k}" for k in range(1, n + 1)]))
    duplicate = next((t for t in names if names.count(t) > 1), None)
    if duplicate:
        raise FileError(label, "test", f"name {duplicate!r} appears twice")
    return BodeData(
        path=label,
        sha256=file_sha256(raw),
        names=names,
        frequency_hz=f,
        amplitude_db=values("amplitude"),
        phase_lag_deg=values("phase_lag"),
        amplitude_std_db=values("amplitude_std"),
        phase_std_deg=values("phase_std"),
        pilot_amplitude_m=values("pilot_amplitude"),
        static_load_n=values("static_load"),
        dynamic_load_n=values("dynamic_load"),
    )


def read_time_log(path: str | Path) -> TimeLog:
    """Read a time log (CSV, or Parquet for ``.parquet``): ``t_s``, ``x_i_m``, ``x_p_m``,
    optional ``P_A_pa``, ``P_B_pa``, ``F_ext_n`` (other units by suffix, see the format doc)."""
    label = str(path)
    raw = _read_bytes(path, "time log")
    parquet = Path(path).suffix.lower() in (".parquet", ".pq")
    columns = _parquet_columns(label, raw) if parquet else _csv_columns(label, raw)
    spec = {
        "t": (_TIME, True),
        "x_i": (_LENGTH, True),
        "x_p": (_LENGTH, True),
        "P_A": (_PRESSURE, False),
        "P_B": (_PRESSURE, False),
        "F_ext": (_FORCE, False),
    }
    data: dict[str, np.ndarray] = {}
    used: set[str] = set()
    for quantity, (units, required) in spec.items():
        hit = _unit_column(label, columns, quantity, units, required=required)
        if hit:
            column, unit = hit
            used.add(column)
            data[quantity] = _numbers(label, column, columns[column]) * units[unit]
    unknown = sorted(set(columns) - used)
    if unknown:
        raise FileError(label, unknown[0], "unknown column; see docs/identify-format.md")
    t = data["t"]
    if t.size < 2:
        raise FileError(label, "t", "needs at least two samples")
    step = np.diff(t)
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0)) + 2
        column = next(c for c in used if c.lower().startswith("t_"))
        raise FileError(label, f"{column} (row {k})", "must increase strictly")
    extra = {k: v for k, v in data.items() if k not in ("t", "x_i", "x_p")}
    return TimeLog(label, file_sha256(raw), t, data["x_i"], data["x_p"], extra)
