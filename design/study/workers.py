"""Several workers on one study: ``swashlab study run FILE --workers N`` and ``study worker``.

Every worker runs the study's Optuna search on the study's one storage (the journal file for
processes on one machine, a database URL across machines) with its own lease on a slot
(:class:`~swashlab.design.optimise.storage.Lease`): the trial budget is shared, a dead worker's
RUNNING trials are failed and retried by the live ones, and each worker returns when the budget
is complete. The process that ran ``study run`` (slot 0) then does the rest once: the IPOPT
polish, the exact re-check and the record (:func:`~swashlab.design.study.run.run_study`).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from typing import Any

from swashlab.design.optimise.base import Budget
from swashlab.design.optimise.registry import OPTIMISERS
from swashlab.design.optimise.search import OptunaSearch, PlanChanged
from swashlab.design.study.run import StudyContext, open_store, run_study, study_problem
from swashlab.design.study.schema import Study
from swashlab.models.errors import FileError, FilePlanChanged

__all__ = ["run_worker", "run_workers", "search_method"]


def search_method(study: Study) -> str:
    """The Optuna sampler a study's workers share (``optuna+ipopt`` searches with TPE)."""
    entry = OPTIMISERS[study.optimizer.method]
    if not entry.resumable:
        raise FileError(
            study.source,
            "optimizer.method",
            f"{entry.name} keeps no storage, so it cannot be shared by workers;"
            " use an optuna method",
        )
    if study.robust is not None:
        raise FileError(
            study.source, "robust", "robust studies run in one process (no --workers yet)"
        )
    return entry.name if entry.name.startswith("optuna-") else "optuna-tpe"


def run_worker(study: Study, *, quick: bool = False, slot: int = 1) -> dict[str, Any]:
    """One more worker: the study's search on its storage until the shared budget is complete
    (on ``slot``, or the first free slot after it); returns the search's record."""
    method = search_method(study)
    ctx = StudyContext(study)
    o = study.optimizer
    store, lease = open_store(study, slot)
    try:
        result = OptunaSearch(method).run(
            study_problem(ctx),
            Budget(o.trial_budget(quick), o.batch_size, 0, o.max_iter),
            seed=study.study.seed,
            store=store,
        )
        taken = lease.slot
    except PlanChanged as exc:
        raise FilePlanChanged(
            study.source,
            "study.name",
            f"{store.where} holds trials of a different problem"
            f" ({', '.join(exc.changed)} changed); this worker's study file is not the study's",
        ) from None
    finally:
        lease.release()
    return {**result.record["optuna"], "slot": taken}


def run_workers(
    study: Study,
    workers: int,
    *,
    quick: bool = False,
    progress: Callable[..., Any] | None = None,
) -> dict:
    """``workers`` processes on the study: this one (slot 0, which writes the record) and
    ``workers - 1`` ``swashlab study worker`` processes on slots 1, 2, ...; the record."""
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
        record = run_study(study, quick=quick, progress=progress)
    finally:
        for child in children:
            child.wait()
    return record
