"""Several workers on one study: ``swashlab study run FILE --workers N`` and ``study worker``.

Every worker runs the study's Optuna search on the study's one storage (the journal file for
processes on one machine, a database URL across machines) with its own lease on a slot
(:class:`~swashlab.design.optimise.storage.Lease`): the trial budget is shared, a dead worker's
RUNNING trials are failed and retried by the live ones. Then the polish is shared too
(:mod:`~swashlab.design.optimise.tasks`): every worker claims IPOPT starts stored as tasks until
none is left (a dead worker's start is claimed again), and the one worker that takes the
record claim does the exact re-check, ``[acceptance]``, the robust exchange and the record; the
others return once it is written, naming who wrote it.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from typing import Any

from swashlab.design.optimise.registry import OPTIMISERS
from swashlab.design.optimise.tasks import RecordWritten, Shared
from swashlab.design.study.run import load_result, open_store, run_study
from swashlab.design.study.schema import Study
from swashlab.models.errors import FileError

__all__ = ["run_worker", "run_workers", "search_method"]


def search_method(study: Study) -> str:
    """The Optuna sampler a study's workers share (``optuna+ipopt`` searches with TPE); a
    method that keeps no storage is refused (one line naming the file and field)."""
    entry = OPTIMISERS[study.optimizer.method]
    if not entry.resumable:
        raise FileError(
            study.source,
            "optimizer.method",
            f"{entry.name} keeps no storage, so it cannot be shared by workers;"
            " use an optuna method",
        )
    return entry.name if entry.name.startswith("optuna-") else "optuna-tpe"


def run_worker(
    study: Study,
    *,
    quick: bool = False,
    slot: int = 1,
    progress: Callable[..., Any] | None = None,
    accept: Callable[..., dict] | None = None,
) -> dict[str, Any]:
    """One worker on the study's storage (on ``slot``, or the first free slot after it): the
    search until the shared budget is complete, IPOPT starts until none is left, and the
    record if this worker takes its claim. Returns ``slot``, ``record`` (None when another
    worker wrote it) and ``written_by`` (that worker: slot, host, pid, the record's path)."""
    search_method(study)
    store, lease = open_store(study, slot)
    try:
        shared = Shared(store, study.file_hash)
        record = run_study(study, quick=quick, progress=progress, accept=accept, shared=shared)
        return {"slot": lease.slot, "record": record, "written_by": None}
    except RecordWritten as exc:
        return {"slot": lease.slot, "record": None, "written_by": exc.holder}
    finally:
        lease.release()


def run_workers(
    study: Study,
    workers: int,
    *,
    quick: bool = False,
    progress: Callable[..., Any] | None = None,
    accept: Callable[..., dict] | None = None,
) -> dict:
    """``workers`` processes on the study: this one (slot 0) and ``workers - 1``
    ``swashlab study worker`` processes on slots 1, 2, ...; the record (whichever wrote it)."""
    search_method(study)
    if workers < 1:
        raise FileError(study.source, "", f"--workers must be at least 1, got {workers}")
    children = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "swashlab.design.cli",
                "study",
                "worker",
                str(study.source),
                "--slot",
                str(k),
                *(["--quick"] if quick else []),
            ],
            stdout=subprocess.DEVNULL,
        )
        for k in range(1, workers)
    ]
    try:
        done = run_worker(study, quick=quick, slot=0, progress=progress, accept=accept)
    finally:
        for child in children:
            child.wait()
    return done["record"] if done["record"] is not None else load_result(study.results_dir)
