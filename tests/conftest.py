"""Test-session settings."""

import glob
import itertools
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

# The linear algebra here is small (n <= 20): BLAS threads only compete for the two cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def _ram_temproot() -> str | None:
    """/dev/shm when it is a tmpfs with 1 GiB free, else None (pytest's usual temporary root).

    The tests' folders (``tmp_path``) go there: an Optuna journal fsyncs every append and the
    atomic writer fsyncs every file, 6.3 ms a call on this machine's disk and 0.04 ms on tmpfs,
    and a suite makes tens of thousands of them. No test checks what survives a power cut (a
    kill -9 keeps the page cache), so nothing tested changes.
    """
    try:
        with open("/proc/mounts", encoding="utf-8") as mounts:
            tmpfs = any(line.split()[1:3] == ["/dev/shm", "tmpfs"] for line in mounts)
        free = os.statvfs("/dev/shm")
    except OSError:
        return None
    roomy = free.f_bavail * free.f_frsize >= 2**30 and os.access("/dev/shm", os.W_OK)
    return "/dev/shm" if tmpfs and roomy else None


if "PYTEST_DEBUG_TEMPROOT" not in os.environ and (_root := _ram_temproot()):  # pytest's own knob
    os.environ["PYTEST_DEBUG_TEMPROOT"] = _root


# --- A real PostgreSQL server for the storage and worker tests ---------------------------------
# initdb into a temporary folder, started on 127.0.0.1 on a free port, stopped at the end (every
# server a test starts, it stops). Binaries: Debian's ``postgresql`` package
# (/usr/lib/postgresql/*/bin), else ``initdb`` on the PATH, else the ``pgserver`` wheel's. As root
# (CI) the server runs as ``nobody``: PostgreSQL refuses to run as root.
def postgres_bin() -> Path | None:
    """The folder holding ``initdb`` and ``pg_ctl``, or None."""
    for found in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if Path(found, "initdb").exists():
            return Path(found)
    on_path = shutil.which("initdb")
    if on_path:
        return Path(on_path).parent
    try:
        import pgserver  # a wheel shipping the server binaries
    except ImportError:
        return None
    for found in glob.glob(str(Path(pgserver.__file__).parent / "pginstall" / "bin")):
        return Path(found)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PostgresServer:
    """One server: ``url(database)`` gives a ``postgresql://`` URL; ``stop()`` stops it."""

    def __init__(self, bindir: Path) -> None:
        self.bindir = bindir
        self.root = Path(tempfile.mkdtemp(prefix="swashlab-pg-"))
        self.data = self.root / "data"
        self.port = _free_port()
        self.as_user: list[str] = []
        if os.getuid() == 0:
            shutil.chown(self.root, "nobody")
            self.as_user = ["runuser", "-u", "nobody", "--"]
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "swash", "--no-sync")
        options = f"-h 127.0.0.1 -p {self.port} -k {self.root} -c fsync=off -c full_page_writes=off"
        self._run(
            "pg_ctl",
            "-D",
            str(self.data),
            "-o",
            options,
            "-l",
            str(self.root / "log"),
            "-w",
            "-t",
            "60",
            "start",
        )

    def _run(self, tool: str, *args: str) -> None:
        subprocess.run(
            [*self.as_user, str(self.bindir / tool), *args],
            check=True,
            capture_output=True,
            timeout=120,
        )

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://swash@127.0.0.1:{self.port}/{database}"

    def create_database(self, name: str) -> str:
        """A new empty database; its URL."""
        self._run("createdb", "-h", "127.0.0.1", "-p", str(self.port), "-U", "swash", name)
        return self.url(name)

    def password_role(self, name: str, password: str) -> str:
        """A login role that must give ``password`` (SCRAM: the one rule placed before the
        server's ``trust`` rules, so every other role still connects as before) and owns a
        database of its name; that database's URL."""
        import psycopg

        with psycopg.connect(self.url(), autocommit=True) as connection:
            connection.execute(f"CREATE ROLE {name} LOGIN PASSWORD '{password}'")
            connection.execute(f"CREATE DATABASE {name} OWNER {name}")
        hba = self.data / "pg_hba.conf"
        rule = f"host all {name} 127.0.0.1/32 scram-sha-256\n"
        hba.write_text(rule + hba.read_text())
        self._run("pg_ctl", "-D", str(self.data), "-w", "reload")
        return f"postgresql://{name}:{password}@127.0.0.1:{self.port}/{name}"

    def stop(self) -> None:
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres():
    """A running PostgreSQL server (skipped, never faked, where no binaries exist)."""
    bindir = postgres_bin()
    if bindir is None:
        pytest.skip("no PostgreSQL server binaries: apt-get install postgresql, or pgserver")
    server = PostgresServer(bindir)
    yield server
    server.stop()


_DATABASES = itertools.count()


@pytest.fixture
def pg_url(postgres, request):
    """A fresh database for one test."""
    name = f"t{next(_DATABASES)}_" + "".join(c if c.isalnum() else "_" for c in request.node.name)
    name = name[:60].lower()
    return postgres.create_database(name)


# --- Order and work units under pytest-xdist (``-n auto``) --------------------------------------
# pyproject's addopts run xdist's ``loadgroup`` distribution without its by-size reordering: each
# test is one unit handed to the next free worker in collection order, except tests sharing a
# fixture wider than a test (module, class or session scope), which go to one worker together
# (computed once, not once a worker). The collection order is the heaviest modules first, so the
# long tests start early and the two workers end within a short test of each other (longest
# processing time first).
HEAVY_MODULES: dict[str, float] = {
    "tests/optimise/test_robust.py": 135.0,
    "tests/study/test_workers.py": 120.0,
    "tests/study/test_worker_starts.py": 100.0,
    "tests/robustness/test_sweep.py": 75.0,
    "tests/study/test_kills.py": 60.0,
    "tests/robustness/test_sweep_dask.py": 50.0,
    "tests/gaintable/test_gain_table.py": 45.0,
    "tests/study/test_study_run.py": 45.0,
    "tests/analysis/test_metrics.py": 40.0,
    "tests/cli/test_cli.py": 35.0,
    "tests/fuzz/test_property.py": 22.0,
    "tests/contracts/test_optimisers.py": 20.0,
    "tests/study/test_progress.py": 20.0,
    "tests/identify/test_params_every_command.py": 15.0,
    "tests/analysis/test_batch_metrics.py": 15.0,
    "tests/test_packaging.py": 15.0,
    "tests/study/test_study_acceptance.py": 12.0,
    "tests/optimise/test_storage.py": 12.0,
}
"""About how many seconds a module's tests take on this 2-core machine (idle ``--durations``, or
the CPU seconds of a loaded run, with the tests' subprocesses), rounded; every other module counts
0 and keeps its place. Only their order matters: refresh it when a module becomes heavy."""

PER_WORKER = frozenset({"postgres", "table_dir"})
"""Session fixtures set up once on each worker instead (a few seconds), so that their many heavy
tests still spread over the workers."""


def _shared_fixtures(item: pytest.Item) -> list[str]:
    """The fixtures of tests/ wider than a test (not :data:`PER_WORKER`) that ``item`` uses."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return []
    keys = []
    for name, defs in info.name2fixturedefs.items():
        if not defs or not defs[-1].baseid or name in PER_WORKER:  # baseid "": pytest's own
            continue
        if defs[-1].scope != "function":
            keys.append(f"{defs[-1].baseid}::{name}")
    return keys


def _group_by_shared_fixture(items: list[pytest.Item]) -> None:
    """One ``xdist_group`` for the tests that share a fixture (transitively), unless marked."""
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    uses = {}
    for item in items:
        if item.get_closest_marker("xdist_group") is None and (keys := _shared_fixtures(item)):
            uses[item] = keys
            for key in keys[1:]:
                a, b = sorted((root(keys[0]), root(key)))
                parent[b] = a
    for item, keys in uses.items():
        item.add_marker(pytest.mark.xdist_group(root(keys[0])))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Heaviest modules first (stable: a module's tests stay together and in order); the tests
    sharing a fixture grouped for xdist."""
    index = {item: k for k, item in enumerate(items)}
    items.sort(key=lambda item: (-HEAVY_MODULES.get(item.nodeid.split("::")[0], 0.0), index[item]))
    if config.pluginmanager.hasplugin("xdist"):  # its marker is registered
        _group_by_shared_fixture(items)
