"""Optuna storages that several workers share safely, and one-line errors for bad URLs.

- ``""``: an Optuna journal file in the results folder (processes on one machine). Its writes
  are serialised by :class:`FlockLock`, an ``flock`` the kernel releases the moment its holder
  dies, so a ``kill -9`` never stalls the next run (Optuna's default symlink lock waits out a
  30 s grace period); a line a killed writer left half-written is cut off under the lock.
- an SQLAlchemy URL (PostgreSQL across machines, or SQLite): checked before anything is written
  (kind, driver, folder, server, credentials, database), ``postgresql://`` mapped to the psycopg
  3 driver (``pip install "swashlab[postgres]"``), the tables created under a PostgreSQL advisory
  lock (two workers on a fresh database otherwise race on ``CREATE TABLE``), and Optuna's
  heartbeat on, so trials of a dead worker are failed and retried.

Every worker holds a :class:`Lease` on a slot number while it runs (an ``flock`` on a file, or a
PostgreSQL session advisory lock, both dropped by the kernel or server when the process dies):
the slot picks the worker's sampler stream, and a free lease is how a worker recognises at once
that another's RUNNING trials are dead (:func:`fail_stale`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import os
import re
import socket
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import TrialState

from swashlab.models.errors import BadInput

__all__ = [
    "CLAIM_WAIT_S",
    "CONNECT_TIMEOUT_S",
    "SLOTLESS_S",
    "SLOT_ATTR",
    "FlockLock",
    "Heartbeat",
    "Lease",
    "StorageError",
    "StorageSpec",
    "check_url",
    "fail_stale",
    "heartbeat_settings",
    "mask_url",
    "open_storage",
    "retry_callback",
]

CONNECT_TIMEOUT_S = 10
"""A server that does not answer within this is reported (the issue allows 30 s)."""
CLAIM_WAIT_S = 2.0
"""PostgreSQL: how long a worker waits for its preferred slot before taking the next free one
(the server drops a killed worker's advisory lock only once it notices the connection died)."""
SLOTLESS_S = 5.0
"""A RUNNING trial without a slot this old is dead (a live worker sets it right after ask)."""
SLOT_ATTR = "swashlab_slot"
"""Trial system attribute: the slot of the worker that asked the trial."""
_ADVISORY_CREATE = 727_312_001
"""PostgreSQL advisory-lock key taken while the tables are created."""
_ADVISORY_SLOT = 727_312_100
"""First key of the per-slot leases (key = this + hash of the study name + slot)."""
_DRIVER_HINT = {
    "psycopg": 'pip install "swashlab[postgres]"',
    "psycopg2": 'pip install "swashlab[postgres]" and write postgresql:// (psycopg 3)',
    "mysqldb": "pip install mysqlclient",
    "pymysql": "pip install pymysql",
}


class StorageError(BadInput):
    """A storage URL that cannot be used; ``problem`` names the masked URL and why."""

    def __init__(self, problem: str) -> None:
        self.problem = problem
        super().__init__(f"study.storage: {problem}")


def heartbeat_settings() -> tuple[int, int]:
    """(heartbeat interval, grace period) [s]: ``SWASHLAB_HEARTBEAT_S`` (default 5) and three
    times that; a RUNNING trial without a heartbeat for the grace period is failed and retried."""
    raw = os.environ.get("SWASHLAB_HEARTBEAT_S", "5")
    try:
        interval = max(1, int(raw))
    except ValueError:
        raise BadInput(f"SWASHLAB_HEARTBEAT_S: not a whole number of seconds: {raw!r}") from None
    return interval, 3 * interval


def mask_url(url: str) -> str:
    """``url`` with its password replaced by ``***`` (for messages and records)."""
    return re.sub(r"(://[^:/@]*:)[^@/]*@", r"\1***@", url)


@dataclass(frozen=True)
class StorageSpec:
    """Where a study's trials live: ``url`` ("" = journal file ``journal``)."""

    url: str
    journal: Path
    where: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "where", mask_url(self.url) if self.url else str(self.journal))

    @property
    def lease_dir(self) -> Path:
        """Folder of the journal's and SQLite's lease files."""
        if self.url.startswith("sqlite"):
            path = _sqlite_path(self.url)
            return path.parent if path else Path.cwd()
        return self.journal.parent


def _sqlite_path(url: str) -> Path | None:
    from sqlalchemy.engine import make_url

    database = make_url(url).database
    return None if database in (None, "", ":memory:") else Path(database).resolve()


class FlockLock:
    """The journal's write lock: ``flock`` on ``<journal>.flock``, released by the kernel when
    the holder dies; on each acquire a half-written last line (a writer killed mid-write) is
    cut off, so the journal stays readable by every later process (Optuna's lock interface:
    ``acquire`` and ``release``)."""

    def __init__(self, journal: str) -> None:
        self._journal = journal
        self._path = journal + ".flock"
        self._fd: int | None = None

    def acquire(self) -> bool:
        fd = os.open(self._path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        self._fd = fd
        _cut_partial_line(self._journal)
        return True

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


def _cut_partial_line(path: str) -> None:
    with open(path, "rb+") as f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return
        end = size
        while end > 0:
            start = max(0, end - 65536)
            f.seek(start)
            chunk = f.read(end - start)
            cut = chunk.rfind(b"\n")
            if cut >= 0:
                f.truncate(start + cut + 1)
                return
            end = start
        f.truncate(0)


def open_storage(spec: StorageSpec, *, slot_callback=None):
    """The Optuna storage of ``spec``; a URL that cannot be used raises :class:`BadInput` in
    one line naming it (password masked) before anything is written.

    ``slot_callback(study, trial)`` replaces the retry of a heartbeat-stale trial (RDB only).
    """
    if not spec.url:
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        spec.journal.parent.mkdir(parents=True, exist_ok=True)
        path = str(spec.journal)
        return JournalStorage(JournalFileBackend(path, lock_obj=FlockLock(path)))
    url, engine_kwargs = check_url(spec.url)
    # ask/tell with our own heartbeat thread (Heartbeat) is what Optuna's warning asks for
    warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed to be used")
    interval, grace = heartbeat_settings()
    callback = slot_callback or retry_callback()
    kwargs: dict[str, Any] = {"heartbeat_interval": interval, "grace_period": grace}
    if hasattr(optuna.storages, "RetryHeartbeatStaleTrialCallback"):
        kwargs["heartbeat_stale_trial_callback"] = callback
    else:  # Optuna < 4.9
        kwargs["failed_trial_callback"] = callback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with _create_lock(url, engine_kwargs):
            try:
                return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs, **kwargs)
            except Exception as exc:  # a server that went away between check and open
                raise StorageError(f"{mask_url(spec.url)}: {_first_line(exc)}") from None


def retry_callback(max_retry: int | None = 3):
    cls = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
    cls = cls or optuna.storages.RetryFailedTrialCallback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cls(max_retry=max_retry)


def _first_line(exc: BaseException) -> str:
    inner = getattr(exc, "orig", None) or exc
    text = str(inner).strip().splitlines()
    return " ".join(text[0].split()) if text else type(inner).__name__


def check_url(raw: str) -> tuple[str, dict]:
    """The URL to give SQLAlchemy (``postgresql://`` → psycopg 3) and its engine arguments,
    after connecting once; any failure is one :class:`BadInput` line naming the masked URL."""
    import sqlalchemy
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    shown = mask_url(raw)

    def bad(problem: str) -> StorageError:
        return StorageError(f"{shown}: {problem}")

    try:
        url = make_url(raw)
    except ArgumentError:
        raise bad("not an SQLAlchemy URL (e.g. postgresql://user@host/db)") from None
    if url.drivername in ("postgresql", "postgres"):
        url = url.set(drivername="postgresql+psycopg")
    try:
        dialect = url.get_dialect()
    except NoSuchModuleError:
        raise bad(f"unknown database kind {url.drivername!r}") from None
    driver = url.get_driver_name()
    try:
        dialect.import_dbapi() if hasattr(dialect, "import_dbapi") else dialect.dbapi()
    except ImportError as exc:
        hint = _DRIVER_HINT.get(driver, "install it")
        raise bad(
            f"the database driver {driver!r} is not installed ({exc.name or exc}); {hint}"
        ) from None
    engine_kwargs: dict[str, Any] = {}
    backend = url.get_backend_name()
    if backend == "sqlite":
        path = _sqlite_path(str(url))
        if path is not None and not path.parent.is_dir():
            raise bad(f"the folder {path.parent} does not exist")
        engine_kwargs["connect_args"] = {"timeout": CONNECT_TIMEOUT_S}
    elif backend == "postgresql":
        engine_kwargs["connect_args"] = {"connect_timeout": CONNECT_TIMEOUT_S}
    elif backend == "mysql":
        engine_kwargs["connect_args"] = {"connect_timeout": CONNECT_TIMEOUT_S}
    rendered = url.render_as_string(hide_password=False)
    engine = sqlalchemy.create_engine(rendered, poolclass=sqlalchemy.pool.NullPool, **engine_kwargs)
    try:
        with engine.connect():
            pass
    except Exception as exc:
        message = _first_line(exc)
        if url.password:
            message = message.replace(str(url.password), "***")
        raise bad(f"cannot connect: {message}") from None
    finally:
        engine.dispose()
    return rendered, engine_kwargs


@contextlib.contextmanager
def _create_lock(url: str, engine_kwargs: dict):
    """Serialise table creation across workers (PostgreSQL advisory lock; others: nothing)."""
    if not url.startswith("postgresql"):
        yield
        return
    import sqlalchemy

    engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool, **engine_kwargs)
    try:
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": _ADVISORY_CREATE})
            try:
                yield
            finally:
                conn.execute(
                    sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": _ADVISORY_CREATE}
                )
    finally:
        engine.dispose()


class Lease:
    """A live worker's claim on slot ``slot`` of a study, held until :meth:`release` or death.

    Journal and SQLite: an ``flock`` on ``.<study>.slot-<k>.lease`` beside the journal or
    database file; PostgreSQL: a session
    advisory lock on its own connection. Other databases have no lease: every worker then takes
    a new slot and stale trials wait for the heartbeat's grace period.
    """

    def __init__(self, spec: StorageSpec, study_name: str, preferred: int = 0) -> None:
        self.spec, self.study_name, self.preferred = spec, study_name, preferred
        self.slot: int = -1
        self._fd: int | None = None
        self._conn = None
        self._engine = None
        self.kind = "file" if not spec.url or spec.url.startswith("sqlite") else "none"
        if spec.url.startswith(("postgresql", "postgres")):
            self.kind = "postgres"

    def _file(self, slot: int) -> Path:
        return self.spec.lease_dir / f".{self.study_name}.slot-{slot}.lease"

    def _key(self, slot: int) -> int:
        import zlib

        return _ADVISORY_SLOT + (zlib.crc32(self.study_name.encode()) % 1_000_000) * 1000 + slot

    def _pg(self):
        if self._conn is None:
            import sqlalchemy

            url, kwargs = check_url(self.spec.url)
            self._engine = sqlalchemy.create_engine(
                url, poolclass=sqlalchemy.pool.NullPool, **kwargs
            )
            self._conn = self._engine.connect()
        return self._conn

    def _try(self, slot: int) -> bool:
        if self.kind == "file":
            self.spec.lease_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(self._file(slot), os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                return False
            os.write(fd, f"{socket.gethostname()} {os.getpid()}\n".encode())
            self._fd = fd
            return True
        if self.kind == "postgres":
            import sqlalchemy

            conn = self._pg()
            got = conn.execute(
                sqlalchemy.text("SELECT pg_try_advisory_lock(:k)"), {"k": self._key(slot)}
            ).scalar()
            conn.commit()
            return bool(got)
        return True

    def claim(self, used: set[int] | None = None) -> int:
        """Take the preferred slot if free, else the first free one after it; returns it
        (claimed once: after the plan check, so a refused run writes nothing).

        ``used``: slots that already asked trials (a database without leases never reuses one).
        """
        if self.slot >= 0:
            return self.slot
        slot = self.preferred
        if self.kind == "postgres":
            # a killed holder's lock lasts until its server process notices: wait for it, so a
            # resumed run keeps its slot and with it its sampler stream
            deadline = time.monotonic() + CLAIM_WAIT_S
            while time.monotonic() < deadline:
                if self._try(slot):
                    self.slot = slot
                    return slot
                time.sleep(0.1)
        while True:
            if (self.kind != "none" or slot not in (used or set())) and self._try(slot):
                self.slot = slot
                return slot
            slot += 1

    def alive(self, slot: int) -> bool | None:
        """Whether slot ``slot`` is held by a live worker (None: this storage cannot tell)."""
        if slot == self.slot:
            return True
        if self.kind == "file":
            path = self._file(slot)
            if not path.exists():
                return False
            fd = os.open(path, os.O_RDWR)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            finally:
                os.close(fd)  # closing drops a lock we took
            return False
        if self.kind == "postgres":
            import sqlalchemy

            conn = self._pg()
            key = {"k": self._key(slot)}
            got = conn.execute(sqlalchemy.text("SELECT pg_try_advisory_lock(:k)"), key).scalar()
            if got:
                conn.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), key)
            conn.commit()
            return not got
        return None

    def release(self) -> None:
        """Give the slot up (a process that dies gives it up too)."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
        if self._conn is not None:
            self._conn.close()
            self._engine.dispose()
            self._conn = self._engine = None
        self.slot = -1


class Heartbeat:
    """Records Optuna heartbeats of this worker's RUNNING trials from a thread (RDB storage;
    ask/tell does not start Optuna's own heartbeat thread); a no-op on the journal."""

    def __init__(self, storage) -> None:
        self.storage = storage
        self.trials: set[int] = set()
        self._stop = threading.Event()
        self._thread = None
        if optuna.storages._heartbeat.is_heartbeat_enabled(storage):
            interval = storage.get_heartbeat_interval()
            self._thread = threading.Thread(target=self._beat, args=(interval,), daemon=True)
            self._thread.start()

    def add(self, trial_id: int) -> None:
        self.trials.add(trial_id)
        if self._thread is not None:
            self.storage.record_heartbeat(trial_id)

    def _beat(self, interval: int) -> None:
        while not self._stop.wait(interval):
            for trial_id in list(self.trials):
                with contextlib.suppress(Exception):
                    self.storage.record_heartbeat(trial_id)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


def fail_stale(
    study: optuna.Study, lease: Lease | None, keep=None, *, takeover: bool = False
) -> list[int]:
    """Fail the RUNNING trials of dead workers and enqueue their retries; returns their numbers.

    Dead: the trial's slot lease is free (at once), or on RDB storage no heartbeat for the grace
    period (Optuna's own check). ``keep(trial)`` True: fail without a retry (the trial the
    restarted worker's sampler draws again itself); ``takeover``: the trials of this worker's own
    slot are an earlier, dead holder's (at start-up); a trial without a slot is dead after
    :data:`SLOTLESS_S`; ``lease`` None: one process
    alone on the storage, every RUNNING trial is dead. Another live worker's trials
    are never touched; two workers failing one trial is harmless (the second update is refused).
    """
    retry = retry_callback()
    failed = []
    running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    if lease is None:  # one process without a lease (a library caller): all of them are dead
        lease, takeover = Lease(StorageSpec("", Path("none")), "none"), True
        lease.kind = "alone"
    for t in running:
        slot = t.system_attrs.get(SLOT_ATTR)
        if lease.kind == "alone":
            pass
        elif slot is None:  # killed between ask and the slot's attribute, or just asked
            age = _dt.datetime.now() - (t.datetime_start or _dt.datetime.now())
            if age.total_seconds() < SLOTLESS_S:
                continue
        elif int(slot) == lease.slot and takeover:
            pass  # this worker's earlier life: its lease was free when this worker claimed it
        elif lease.alive(int(slot)) is not False:
            continue
        try:
            if not study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL):
                continue
        except optuna.exceptions.UpdateFinishedTrialError:
            continue
        failed.append(t.number)
        if keep is None or not keep(t):
            retry(study, study._storage.get_trial(t._trial_id))
    optuna.storages.fail_stale_trials(study)  # RDB heartbeat: slots without a lease
    return failed
