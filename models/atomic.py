"""Atomic file writing: every file swashlab writes appears whole or not at all.

The one writer of the package (``swashlab.design.records`` re-exports it for design): a
temporary file in the target's folder, renamed over the target when writing succeeded.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

__all__ = ["atomic_path", "write_bytes_atomic", "write_text_atomic"]


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A new temporary file beside ``path`` for the block to write; renamed over ``path`` when
    the block succeeds, removed when it fails (``path`` is then as it was).

    Same folder, so the rename is atomic; the file gets the mode a plain ``open`` would give
    (0o666 less the umask), not ``mkstemp``'s 0o600. ``suffix`` ends the temporary name (a
    writer that infers the format from the name needs the real one, e.g. ``.png``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def write_bytes_atomic(
    path: str | Path, write: Callable[[IO[bytes]], None], *, sync: bool = False
) -> None:
    """``write(handle)`` into a temporary file beside ``path``, then renamed over ``path``
    (:func:`atomic_path`).

    ``sync`` also forces the bytes to disk before the rename (``fsync``, milliseconds a file):
    for exports that must survive a power cut, not for the records a run rewrites as it goes.
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        write(handle)
        if sync:
            handle.flush()
            os.fsync(handle.fileno())


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes_atomic(path, lambda handle: handle.write(text.encode("utf-8")))
