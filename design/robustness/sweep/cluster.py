"""Sweeps on a Dask cluster: chunks as tasks, results back in order to the one writing client.

``swashlab sweep FILE --dask ADDRESS`` connects to an existing ``distributed`` scheduler
(``tcp://host:8786``, ``host:8786``); ``--dask local:N`` starts a ``LocalCluster`` of N worker
processes (one thread each) and closes it at the end. Each chunk of sample values is one task
(:func:`evaluate_chunk`); a worker builds the sweep's :class:`~.engine.Engine` once and keeps it
for the sweep's later chunks. The client (:func:`evaluated`) keeps a bounded window of chunks in
flight and hands the results back in chunk order, so :func:`~.run.run_sweep` writes the parts
(:mod:`.checkpoint`, atomic) and accumulates exactly as on threads: the same rows, the same
bytes. A worker that dies has its chunks recomputed by Dask (its ``allowed-failures``, 3 by
default, bounds how often one chunk may kill a worker); a chunk is taken in only when it comes
back, and only once, so no row is lost or doubled. Workers need swashlab installed (the same
version: the numbers are the worker's). ``pip install "swashlab[dask]"`` brings ``distributed``.
"""

from __future__ import annotations

import hashlib
import logging
import pickle
import re
import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from swashlab.design.analysis.threads import one_blas_thread
from swashlab.design.limits import MAX_WORKERS
from swashlab.design.robustness.sweep.engine import Engine
from swashlab.models.errors import BadInput

if TYPE_CHECKING:
    from swashlab.design.robustness.sweep.spec import Sweep

__all__ = ["CONNECT_SECONDS", "connect", "describe", "evaluate_chunk", "evaluated"]

CONNECT_SECONDS = 10
"""How long a scheduler address may take to answer before it is refused (one line, exit 2)."""
_ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss|inproc|ucx)://)?[^\s/:]+(?::\d{1,5})?$")
_LOCAL = re.compile(r"^local:(\d+)$")

_engines: dict[tuple[str, str], Engine] = {}
_engines_lock = threading.Lock()


def _local_workers(address: str) -> int | None:
    """N of ``local:N`` (checked against the workers' limit); None for any other address."""
    if not address.startswith("local"):
        return None
    match = _LOCAL.match(address)
    if match is None:
        raise BadInput(f"--dask {address!r}: expected local:N (N worker processes)")
    n = int(match.group(1))
    if not 1 <= n <= MAX_WORKERS:
        raise BadInput(f"--dask {address}: N must be 1..{MAX_WORKERS}, got {n}")
    return n


@contextmanager
def connect(address: str) -> Iterator[Any]:
    """A ``distributed.Client`` for ``address`` (``local:N`` or a scheduler's), closed after.

    Nothing is written before the scheduler answered: an address that does not answer within
    :data:`CONNECT_SECONDS` is a :class:`BadInput` naming it.
    """
    n = _local_workers(address)
    if n is None and not _ADDRESS.match(address):
        raise BadInput(
            f"--dask {address!r}: expected local:N or a scheduler address (tcp://host:8786)"
        )
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BadInput(
            f'--dask {address}: needs the distributed package: pip install "swashlab[dask]"'
        ) from None
    quiet = logging.getLogger("distributed")
    level = quiet.level
    if n is not None:
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        try:
            with Client(cluster, set_as_default=False) as client:
                yield client
        finally:
            quiet.setLevel(logging.CRITICAL)  # workers stopping mid-task are expected here
            try:
                cluster.close()
            finally:
                quiet.setLevel(level)
        return
    quiet.setLevel(logging.CRITICAL)  # one line, not distributed's retry log
    try:
        client = Client(address, timeout=f"{CONNECT_SECONDS}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadInput(
            f"--dask {address}: no Dask scheduler answered within {CONNECT_SECONDS} s "
            f"({reason[:160]})"
        ) from None
    finally:
        quiet.setLevel(level)
    try:
        yield client
    finally:
        client.close()


def describe(client: Any, address: str) -> dict[str, Any]:
    """The cluster as the summary records it: address asked for, workers and threads now."""
    threads = client.nthreads()
    return {
        "address": address,
        "scheduler": client.scheduler.address,
        "workers": len(threads),
        "threads": int(sum(threads.values())),
    }


def evaluate_chunk(
    blob: bytes, key: str, engine: str, values: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, int], dict[str, float]]:
    """On a worker: one chunk's metric arrays, fallback counts and time split (seconds).

    ``blob`` is the pickled :class:`~.spec.Sweep`, ``key`` its digest: the worker builds the
    engine once per sweep and reuses it (only the last sweep's is kept). BLAS runs on one thread,
    as on the threaded path: the cluster's processes use the cores.
    """
    with _engines_lock:
        eng = _engines.get((key, engine))
        if eng is None:
            _engines.clear()
            eng = _engines[(key, engine)] = Engine(pickle.loads(blob), engine)
    before = dict(eng.seconds)
    with one_blas_thread():
        out, fell_back = eng.evaluate(values)
    seconds = {k: v - before.get(k, 0.0) for k, v in eng.seconds.items()}
    return out, dict(fell_back), seconds


def evaluated(
    client: Any,
    items: Iterator[tuple],
    sweep: Sweep,
    engine: str,
    seconds: dict[str, float],
) -> Iterator[tuple]:
    """``(item, (metrics, fallbacks))`` in chunk order, like the threaded ``_evaluated``:
    a window of twice the cluster's threads (plus one) is in flight; ``seconds`` adds up the
    workers' time split. Interrupted: the chunks still queued are cancelled."""
    blob = pickle.dumps(sweep)
    key = hashlib.sha256(blob).hexdigest()
    window = 2 * max(1, sum(client.nthreads().values())) + 1
    pending: deque = deque()
    try:
        for item in items:
            pending.append(
                (item, client.submit(evaluate_chunk, blob, key, engine, item[-1], pure=False))
            )
            if len(pending) > window:
                yield _take(pending, seconds)
        while pending:
            yield _take(pending, seconds)
    finally:
        if pending:
            client.cancel([future for _, future in pending])


def _take(pending: deque, seconds: dict[str, float]) -> tuple:
    item, future = pending.popleft()
    out, fell_back, split = future.result()
    future.release()
    for k, v in split.items():
        seconds[k] = seconds.get(k, 0.0) + v
    return item, (out, fell_back)
