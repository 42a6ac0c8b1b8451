"""Work that the workers of one study share through its Optuna storage: the IPOPT starts as
tasks, and atomic claims (who enqueues the starts, who writes the record).

- :class:`Claim`: an atomic claim on one piece of work, made by creating an Optuna study named
  ``<base>#<generation>`` (a study name is unique in every storage: the journal serialises its
  writes, a database has a unique index, so exactly one creator wins). The winner records
  itself (host, pid, slot, a token) in the study's user attributes and, when the work is done,
  ``done``. A claim whose holder's slot lease is free (:class:`~swashlab.design.optimise.
  storage.Lease`: the holder died) and that is not done is taken over: the next generation.
- :class:`SharedStarts`: the polish of ``optuna+ipopt`` shared by the workers. The first to
  claim ``<study>/starts/<hash>`` (the hash of the search's seeds, the budget and the plan)
  plans the starts (the seeds and the seeded screen, run once), stores them and enqueues them
  as WAITING trials of that study (parameter ``start``, the index); every worker then pops
  them (WAITING → RUNNING is atomic in Optuna's storages) until none is left; each start's
  result (IPOPT status, bandwidth, end point ``x``) is stored in its trial. A dead worker's
  RUNNING start is failed and retried (:func:`~swashlab.design.optimise.storage.fail_stale`:
  its lease is free, or on a database no heartbeat for the grace period). When every start
  is done, the record claim (``<study>/record/<hash>``) decides the one process that
  assembles the result, adds the polished trial and writes the record; the others raise
  :class:`RecordWritten` once it is written (and take it over if its holder dies first).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
import socket
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import optuna
from optuna.trial import TrialState

from swashlab.design.optimise.base import Optimiser, OptimiserResult, Run, Store
from swashlab.design.optimise.storage import SLOT_ATTR, SLOTLESS_S, Heartbeat, fail_stale

__all__ = [
    "CLAIM_POLL_S",
    "POLL_S",
    "Claim",
    "RecordWritten",
    "Shared",
    "SharedClaimed",
    "SharedStarts",
    "digest",
    "holder_text",
    "shared_optimiser",
]

POLL_S = 0.2
"""How often a worker waiting for others' starts or a record claim looks again [s]."""
CLAIM_POLL_S = 0.5
"""How often a worker waiting on a claim's live holder looks again [s] (a record takes longer)."""
_RESULT_ATTR = "result"
"""User attribute of a start's trial: its outcome (``start_record`` plus ``stable``)."""


class RecordWritten(Exception):
    """Another worker wrote (or is the claimed writer of) the study's record; ``holder`` says who
    (host, pid, slot, when)."""

    def __init__(self, holder: dict) -> None:
        self.holder = dict(holder)
        super().__init__(holder_text(self.holder))


def holder_text(holder: dict) -> str:
    """One line naming a claim's holder: ``slot 1 (host pid 123)``."""
    return f"slot {holder.get('slot')} ({holder.get('host')} pid {holder.get('pid')})"


def digest(*parts: Any) -> str:
    """A short hash of JSON-able ``parts`` (floats by their repr): names a shared piece of work,
    so workers that planned the same work find the same name."""
    text = json.dumps(parts, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _quiet() -> None:
    """Optuna's INFO lines (a study created) and experimental-API warnings off, as in the
    search (:func:`~swashlab.design.optimise.search.run_optuna`), which a quick run skips."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def _load(storage, name: str) -> optuna.Study | None:
    try:
        return optuna.load_study(
            study_name=name, storage=storage, sampler=optuna.samplers.RandomSampler()
        )
    except KeyError:
        return None


@dataclass
class Claim:
    """An atomic, takeover-safe claim on the work named ``base`` in ``storage`` by the worker
    holding ``lease`` (see the module docstring)."""

    storage: Any
    lease: Any
    base: str
    token: str = field(default_factory=lambda: secrets.token_hex(8))
    study: optuna.Study | None = None
    """The claim's study (of the live generation) once :meth:`take` returned."""
    _seen: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _quiet()

    def me(self) -> dict:
        """What the claim says of its holder."""
        return {
            "slot": self.lease.slot if self.lease is not None else 0,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "token": self.token,
            "claimed": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }

    def take(self) -> str:
        """``"won"`` (this worker holds it: do the work, then :meth:`done`), ``"done"`` (another
        finished it; :attr:`study` is its study) or ``"busy"`` (a live holder is on it: look
        again later)."""
        generation = 0
        while True:
            name = f"{self.base}#{generation}"
            study = _load(self.storage, name)  # a read first: a refused create costs more
            if study is None:
                try:
                    study = optuna.create_study(
                        study_name=name,
                        storage=self.storage,
                        sampler=optuna.samplers.RandomSampler(),
                    )
                except optuna.exceptions.DuplicatedStudyError:
                    continue  # another worker created it meanwhile: read it
                study.set_user_attr("holder", self.me())
                self.study = study
                return "won"
            attrs = study.user_attrs
            holder = attrs.get("holder")
            self.study = study
            if attrs.get("done"):
                return "done"
            if holder is None:  # just created: the creator writes it next, unless it died
                first = self._seen.setdefault(name, time.monotonic())
                if time.monotonic() - first < SLOTLESS_S:
                    return "busy"
            elif holder.get("token") == self.token:
                return "won"
            elif self._alive(holder):
                return "busy"
            generation += 1  # its holder died before it was done: take it over

    def _alive(self, holder: dict) -> bool:
        if self.lease is None:
            return False  # one process alone on the storage: an unfinished claim is dead
        slot = int(holder.get("slot", -1))
        if slot == self.lease.slot:  # this slot's earlier, dead holder (its lease was free)
            return False
        return self.lease.alive(slot) is not False

    def done(self, **info: Any) -> None:
        """Mark the claimed work done (with ``info``: what and where)."""
        assert self.study is not None
        self.study.set_user_attr("done", {**self.me(), **info})

    def holder(self) -> dict:
        """Who holds (or finished) the claim."""
        attrs = self.study.user_attrs if self.study is not None else {}
        return dict(attrs.get("done") or attrs.get("holder") or {})

    def wait(self) -> str:
        """:meth:`take` until it is ``"won"`` or ``"done"`` (a dead holder is taken over)."""
        while True:
            state = self.take()
            if state != "busy":
                return state
            time.sleep(CLAIM_POLL_S)


@dataclass
class Shared:
    """One worker's part in a study shared by several: its store (with its lease), and the
    record claim once taken (:meth:`claim_record`; then :meth:`written` after the record)."""

    store: Store
    salt: str = ""
    """What else the record depends on (the study file's hash: a changed ``[acceptance]`` or
    budget is a new record; the same file's record is written once)."""
    record: Claim | None = None

    def claim_record(self, key: str) -> None:
        """Take the record claim of the work ``key`` names; returns when this worker holds it,
        raises :class:`RecordWritten` when another wrote the record (waits while a live
        holder writes it, takes a dead holder's over)."""
        if self.record is not None:
            return
        self.store.lease.claim()
        base = f"{self.store.study_name}/record/{digest(key, self.salt)}"
        claim = Claim(self.store.storage, self.store.lease, base)
        if claim.wait() == "done":
            raise RecordWritten(claim.holder())
        self.record = claim

    def written(self, where: str) -> None:
        """The record is written (at ``where``): release the others."""
        if self.record is not None:
            self.record.done(record=where)


class SharedClaimed(Optimiser):
    """``inner`` (the robust exchange) run by one worker only: the holder of the record claim,
    keyed by the run's starts; the others raise :class:`RecordWritten` once it is written."""

    def __init__(self, inner: Optimiser, shared: Shared) -> None:
        self.inner, self.shared = inner, shared

    def solve(self, run: Run) -> OptimiserResult:
        self.shared.claim_record(digest("exchange", self.shared.store.plan, run.problem.starts))
        return self.inner.solve(run)


class SharedStarts(Optimiser):
    """The multi-start IPOPT polish (``inner``, an
    :class:`~swashlab.design.optimise.ipopt.IpoptMultiStart`) with its starts shared as tasks
    in the study's storage (see the module docstring); the result is the one ``inner`` gives
    from the same starts, assembled by the holder of the record claim."""

    def __init__(self, inner, shared: Shared) -> None:
        self.inner, self.shared = inner, shared

    def solve(self, run: Run) -> OptimiserResult:
        started = time.perf_counter()
        store = self.shared.store
        lease = store.lease
        lease.claim()
        key = digest(
            store.plan, run.problem.starts, run.budget.starts, run.budget.max_iter, run.seed
        )
        tasks = self._tasks(run, store, key)
        given = tasks.user_attrs["starts"]
        screen_record = tasks.user_attrs["screen"]
        self._work(run, tasks, given, lease)
        self.shared.claim_record(key)
        outcomes = self._outcomes(tasks, len(given))
        run.progress.phase("ipopt", len(given), "starts")
        starts = [_ipopt_start(run.problem.names, o) for o in outcomes]
        build = max((o.get("build_seconds", 0.0) for o in outcomes), default=0.0)
        result = self.inner.result(
            run, starts, [bool(o["stable"]) for o in outcomes], build, screen_record, started
        )
        for entry, outcome in zip(result.record["ipopt"]["starts"], outcomes, strict=True):
            entry["worker"] = outcome["worker"]
        result.record["ipopt"]["shared"] = {"tasks": tasks.study_name}
        return result

    def _tasks(self, run: Run, store: Store, key: str) -> optuna.Study:
        """The tasks study of the polish ``key`` names: its claimant plans the starts (the
        screen runs once) and enqueues them; every worker reads them from it."""
        claim = Claim(store.storage, store.lease, f"{store.study_name}/starts/{key}")
        if claim.wait() == "won":
            tasks = claim.study
            given, screen_record = self.inner.plan(run)
            tasks.set_user_attr("starts", [[float(x) for x in s] for s in given])
            tasks.set_user_attr("screen", screen_record)
            distribution = optuna.distributions.IntDistribution(0, max(len(given) - 1, 0))
            for k in range(len(given)):
                tasks.add_trial(
                    optuna.trial.create_trial(
                        state=TrialState.WAITING,
                        params={"start": k},
                        distributions={"start": distribution},
                    )
                )
            claim.done(starts=len(given))
        return claim.study

    def _work(self, run: Run, tasks: optuna.Study, given: list, lease) -> None:
        """Pop and run starts until every start is done (a dead worker's start is retried)."""
        from swashlab.design.optimise.ipopt import solve_bandwidth

        storage = tasks._storage
        beat = Heartbeat(storage)
        fail_stale(tasks, lease, takeover=True)
        try:
            while True:
                fail_stale(tasks, lease)
                trials = tasks.get_trials(deepcopy=False)
                done = {t.params["start"] for t in trials if t.state == TrialState.COMPLETE}
                if len(done) == len(given):
                    return
                mine = None
                for t in trials:
                    if t.state != TrialState.WAITING or t.params["start"] in done:
                        continue
                    try:
                        if storage.set_trial_state_values(t._trial_id, TrialState.RUNNING):
                            mine = t
                            break
                    except optuna.exceptions.UpdateFinishedTrialError:
                        continue
                if mine is None:
                    live = {
                        t.params["start"]
                        for t in trials
                        if t.state in (TrialState.RUNNING, TrialState.WAITING)
                    }
                    lost = set(range(len(given))) - done - live
                    if lost and not self._settled(tasks, lost):
                        raise RuntimeError(
                            f"IPOPT start(s) {sorted(lost)} of {tasks.study_name} failed on"
                            " every retry"
                        )
                    time.sleep(POLL_S)
                    continue
                storage.set_trial_system_attr(mine._trial_id, SLOT_ATTR, lease.slot)
                beat.add(mine._trial_id)
                k = int(mine.params["start"])
                run.progress.note(f"ipopt: start {k + 1} of {len(given)} claimed")
                try:
                    one = solve_bandwidth(
                        run.problem.smooth,
                        starts=[given[k]],
                        n_random=0,
                        seed=run.seed,
                        max_iter=run.budget.max_iter,
                        progress=run.progress,
                    )
                except BaseException:
                    storage.set_trial_state_values(mine._trial_id, TrialState.FAIL)
                    raise
                finally:
                    beat.trials.discard(mine._trial_id)
                (s,) = one.starts
                from swashlab.design.optimise.ipopt import start_record

                outcome = {
                    **start_record(run.problem.names, s),
                    "stable": s.evaluation is not None and s.evaluation.stable,
                    "build_seconds": one.build_seconds,
                    "worker": {
                        "slot": lease.slot,
                        "host": socket.gethostname(),
                        "pid": os.getpid(),
                    },
                }
                value = s.bandwidth_hz if math.isfinite(s.bandwidth_hz) else -math.inf
                try:
                    storage.set_trial_user_attr(mine._trial_id, _RESULT_ATTR, outcome)
                    storage.set_trial_state_values(mine._trial_id, TrialState.COMPLETE, [value])
                except optuna.exceptions.UpdateFinishedTrialError:
                    pass  # taken for dead meanwhile (a stalled worker): its retry runs it again
        finally:
            beat.stop()

    @staticmethod
    def _settled(tasks: optuna.Study, lost: set[int]) -> bool:
        """Whether a lost start is only between its failure and its retry (look again)."""
        time.sleep(POLL_S)
        trials = tasks.get_trials(deepcopy=False)
        live = {
            t.params["start"]
            for t in trials
            if t.state in (TrialState.RUNNING, TrialState.WAITING, TrialState.COMPLETE)
        }
        return lost <= live

    @staticmethod
    def _outcomes(tasks: optuna.Study, count: int) -> list[dict]:
        """Each start's stored outcome, in the starts' order (the first completion of each)."""
        found: dict[int, dict] = {}
        for t in tasks.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
            found.setdefault(int(t.params["start"]), t.user_attrs[_RESULT_ATTR])
        return [found[k] for k in range(count)]


def shared_optimiser(name: str, shared: Shared) -> Optimiser:
    """The back end registered as ``name`` with its polish shared by the workers: IPOPT's starts
    as tasks (:class:`SharedStarts`) and the robust exchange run by the record's claimant
    (:class:`SharedClaimed`); a search without a polish as registered."""
    from swashlab.design.optimise.combined import SearchThenPolish
    from swashlab.design.optimise.ipopt import IpoptMultiStart
    from swashlab.design.optimise.registry import optimiser
    from swashlab.design.optimise.robust import RobustExchange
    from swashlab.design.optimise.search import OptunaSearch

    if name != "optuna+ipopt":
        return optimiser(name)
    return SearchThenPolish(
        OptunaSearch("optuna-tpe"),
        SharedStarts(IpoptMultiStart(), shared),
        SharedClaimed(RobustExchange(), shared),
    )


def _ipopt_start(names: Sequence[str], outcome: dict):
    """The :class:`~swashlab.design.optimise.ipopt.IpoptStart` a stored outcome describes
    (without its exact evaluation: the outcome's ``stable`` stands for it)."""
    from swashlab.design.optimise.ipopt import IpoptStart

    return IpoptStart(
        start=tuple(float(outcome["start"][n]) for n in names),
        design=tuple(float(outcome["design"][n]) for n in names),
        status=outcome["status"],
        success=bool(outcome["success"]),
        iterations=int(outcome["iterations"]),
        seconds=float(outcome["seconds"]),
        bandwidth_hz=float(outcome["bandwidth_hz"]),
        evaluation=None,
        reason=outcome["reason"],
    )
