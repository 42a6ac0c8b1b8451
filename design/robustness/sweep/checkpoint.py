"""Resumable sweeps: every evaluated chunk on disk until the run is complete.

While :func:`~.run.run_sweep` runs, each evaluated chunk is written, in chunk order, as
``<results>/samples.parts/part-<index>.parquet`` (temporary file, then rename), its metric
columns in float64 whatever the stored precision, so the accumulator's state can be rebuilt
from it exactly; ``progress.json`` beside the parts, rewritten atomically after each one, holds
the fingerprint of what the rows mean and the number of chunks done. A run that finds parts with
its own fingerprint replays them instead of evaluating them again; any other parts folder is
removed. At the end the parts become ``samples.parquet`` (one row group each, the stored
precision) and the folder goes.
"""

from __future__ import annotations

import json
import shutil
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swashlab.design.records import atomic_path, to_jsonable, write_json_atomic
from swashlab.design.robustness.sweep.accumulate import record_batch

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = ["PARTS_DIR", "PROGRESS_FILE", "Parts", "fingerprint", "part_columns"]

PARTS_DIR = "samples.parts"
"""The results' folder of the chunks done so far while a sweep runs (gone when it finishes)."""
PROGRESS_FILE = "progress.json"
"""In :data:`PARTS_DIR`: the fingerprint of the sweep and how many chunks are done."""
FORMAT = 1
_FALLBACKS = b"swashlab.fallback_samples"


def fingerprint(sweep: Sweep, *, engine: str, compiled: bool, chunk: int, columns) -> dict:
    """Everything that decides a sweep's rows, as JSON: parts of another fingerprint are never
    mixed in. ``file_sha256`` covers the file bytes and ``--study``/``--table``/``--set``; the
    resolved design, ranges and constraints are there too (a re-run study changes the design
    without changing the file), and the versions of the code that computes the numbers."""
    info, d = sweep.plan.sweep, sweep.design
    versions = {}
    for package in ("swashlab", "casadi", "numpy", "scipy"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    raw = {
        "format": FORMAT,
        "file_sha256": sweep.file_hash,
        "samples": sweep.row_count(),
        "sampler": info.sampler,
        "seed": info.seed,
        "grid_points": info.grid_points,
        "precision": info.precision,
        "chunk": chunk,
        "engine": engine,
        "compiled_matrices": compiled,
        "usage_frequency_hz": sweep.usage_frequency_hz,
        "ranges": {
            name: [lo, hi, float(nom)]
            for (name, (lo, hi)), nom in zip(sweep.ranges.items(), sweep.nominal, strict=True)
        },
        "design": {
            "kind": d.kind,
            "structure": d.structure.key,
            "params": d.params.as_dict(),
            "controller": d.controller.as_dict(),
        },
        "constraints": [[c.label, c.min, c.max] for c in sweep.constraints],
        "columns": list(columns),
        "versions": versions,
    }
    return json.loads(json.dumps(to_jsonable(raw), sort_keys=True, default=str))


class Parts:
    """The chunks of one sweep run on disk (see the module)."""

    def __init__(self, out_dir: Path, fingerprint: dict, schema) -> None:
        self.folder = out_dir / PARTS_DIR
        self.fingerprint = fingerprint
        self.schema = schema  # the parts' own: metrics in float64

    def path(self, index: int) -> Path:
        """The file of part ``index``."""
        return self.folder / f"part-{index:06d}.parquet"

    def stored(self) -> int:
        """Chunks done by an earlier run of this very sweep (0 if none; other parts removed)."""
        try:
            progress = json.loads((self.folder / PROGRESS_FILE).read_text(encoding="utf-8"))
            done = int(progress["chunks"]) if progress["fingerprint"] == self.fingerprint else 0
        except (OSError, ValueError, KeyError, TypeError):
            done = 0
        if done <= 0:
            self.remove()
        self.folder.mkdir(parents=True, exist_ok=True)
        for leftover in self.folder.glob("*.tmp"):
            leftover.unlink(missing_ok=True)
        return max(done, 0)

    def read(self, index: int, rows: int) -> tuple[Any, dict[str, int]] | None:
        """Part ``index`` (``rows`` rows) and its fallback counts; None if it is unusable."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(self.path(index))
            counts = json.loads((table.schema.metadata or {})[_FALLBACKS])
            table = table.replace_schema_metadata(None)
        except (OSError, ValueError, KeyError, pa.ArrowException):
            return None
        if table.num_rows != rows or not table.schema.equals(self.schema):
            return None
        return table, {str(k): int(v) for k, v in counts.items()}

    def write(self, index: int, columns, fallbacks: dict[str, int], chunks: int) -> None:
        """Part ``index`` from ``columns`` (by name), then ``progress.json``: ``chunks`` done."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_batches([record_batch(self.schema, columns)])
        table = table.replace_schema_metadata({_FALLBACKS: json.dumps(fallbacks)})
        with atomic_path(self.path(index)) as tmp:
            pq.write_table(table, tmp, compression="zstd")
        write_json_atomic(
            self.folder / PROGRESS_FILE, {"fingerprint": self.fingerprint, "chunks": chunks}
        )

    def assemble(self, target: Path, schema, chunks: int) -> None:
        """``target`` from parts 0..``chunks``-1, one row group each in ``schema``, atomically."""
        import pyarrow.parquet as pq

        with (
            atomic_path(target) as tmp,
            pq.ParquetWriter(tmp, schema, compression="zstd") as writer,
        ):
            for index in range(chunks):
                table = pq.read_table(self.path(index))
                columns = {name: table.column(name).to_numpy() for name in schema.names}
                writer.write_batch(record_batch(schema, columns))

    def remove(self) -> None:
        """Delete the parts folder (once the samples file is complete)."""
        shutil.rmtree(self.folder, ignore_errors=True)


def part_columns(table) -> dict[str, np.ndarray]:
    """A part's columns as numpy arrays by name."""
    return {name: table.column(name).to_numpy() for name in table.column_names}
