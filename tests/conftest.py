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
