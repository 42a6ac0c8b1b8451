"""Study storages: bad URLs refused in one line, the journal's lock after a kill, concurrent
first use of a fresh PostgreSQL database (a real server from tests/conftest.py)."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import optuna
import pytest

from swashlab.design.cli import main
from swashlab.design.optimise.storage import FlockLock, StorageSpec, mask_url, open_storage

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _study_file(tmp_path: Path, storage: str) -> Path:
    text = (STUDIES / "max-bandwidth.toml").read_text()
    text = text.replace(
        "[study]\n", f'[study]\nresults = "{tmp_path / "results"}"\nstorage = "{storage}"\n', 1
    )
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def _refused(tmp_path: Path, storage: str, capsys) -> str:
    started = time.perf_counter()
    code = main(["study", "run", str(_study_file(tmp_path, storage)), "--quick", "--no-progress"])
    seconds = time.perf_counter() - started
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert seconds < 30
    assert not (tmp_path / "results").exists()  # nothing written
    assert err.count("\n") == 1 and err.startswith("swashlab: error: ")
    assert "study.toml: study.storage: " in err
    assert "secret" not in err
    return err


@pytest.mark.parametrize(
    "storage, why",
    [
        ("postgresql://u:secret@127.0.0.1:1/db", "cannot connect"),
        ("foo://bar", "unknown database kind 'foo'"),
        ("sqlite:////nonexistent/dir/x.db", "the folder /nonexistent/dir does not exist"),
        ("mysql://u:secret@127.0.0.1/db", "the database driver 'mysqldb' is not installed"),
        ("postgresql://u:secret@256.1.1.1:5432/db", "cannot connect"),
    ],
)
def test_an_unusable_storage_url_is_one_line_naming_it_masked(tmp_path, capsys, storage, why):
    err = _refused(tmp_path, storage, capsys)
    assert mask_url(storage) in err and why in err


def test_unknown_database_and_role_on_a_live_server_are_one_line(tmp_path, capsys, postgres):
    err = _refused(tmp_path / "a", postgres.url("nosuchdb"), capsys)
    assert 'database "nosuchdb" does not exist' in err
    wrong = postgres.url().replace("swash@", "intruder:secret@")
    err = _refused(tmp_path / "b", wrong, capsys)
    assert 'role "intruder" does not exist' in err and "intruder:***@" in err


def test_wrong_credentials_are_one_line_with_the_password_masked(tmp_path, capsys, postgres):
    right = postgres.password_role("guarded", "right")
    wrong = right.replace(":right@", ":secret@")
    err = _refused(tmp_path / "a", wrong, capsys)
    assert 'password authentication failed for user "guarded"' in err
    assert "guarded:***@127.0.0.1" in err
    # the right password opens the same storage: the refusal was the password's
    open_storage(StorageSpec(right, tmp_path / "journal")).get_all_studies()


def test_a_missing_postgresql_driver_is_named_with_the_extra(tmp_path):
    study = _study_file(tmp_path, "postgresql://u:secret@127.0.0.1:5432/db")
    code = textwrap.dedent(f"""
        import sys
        sys.modules["psycopg"] = None  # as if psycopg were not installed
        from swashlab.design.cli import main
        sys.exit(main(["study", "run", {str(study)!r}, "--quick", "--no-progress"]))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1
    assert "the database driver 'psycopg' is not installed" in done.stderr
    assert 'pip install "swashlab[postgres]"' in done.stderr
    assert "postgresql://u:***@127.0.0.1:5432/db" in done.stderr
    assert not (tmp_path / "results").exists()


def test_a_lock_held_by_a_killed_process_does_not_stall_the_next_writer(tmp_path):
    journal = tmp_path / "optuna-journal.log"
    journal.write_bytes(b"")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from swashlab.design.optimise.storage import FlockLock\n"
            f"FlockLock({str(journal)!r}).acquire()\n"
            "open(sys.argv[1], 'ab').write(b'{\"op_code\": 0, \"half a li')\n"  # killed mid-write
            "print('held', flush=True)\n"
            "time.sleep(600)\n",
            str(journal),
        ],
        stdout=subprocess.PIPE,
    )
    assert holder.stdout.readline() == b"held\n"
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    started = time.perf_counter()
    storage = open_storage(StorageSpec("", journal))
    optuna.create_study(study_name="after-kill", storage=storage)
    seconds = time.perf_counter() - started
    assert seconds < 1.0  # Optuna's symlink lock waits out its 30 s grace period here
    # the half-written line was cut off under the lock: a fresh reader reads every line
    again = open_storage(StorageSpec("", journal))
    assert [s.study_name for s in again.get_all_studies()] == ["after-kill"]


def test_the_flock_is_exclusive_between_processes(tmp_path):
    journal = tmp_path / "j.log"
    journal.write_bytes(b"")
    lock = FlockLock(str(journal))
    lock.acquire()
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys\n"
            "fd = os.open(sys.argv[1], os.O_RDWR)\n"
            "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\nexcept BlockingIOError:\n"
            "    sys.exit(3)\n",
            str(journal) + ".flock",
        ],
        timeout=30,
    )
    lock.release()
    assert probe.returncode == 3


def test_concurrent_first_use_of_a_fresh_postgresql_database(pg_url):
    """Four processes open the same fresh database at once: the tables are created once."""
    code = (
        "import sys, optuna\n"
        "from pathlib import Path\n"
        "from swashlab.design.optimise.storage import StorageSpec, open_storage\n"
        "s = open_storage(StorageSpec(sys.argv[1], Path('unused')))\n"
        "optuna.create_study(study_name='race', storage=s, load_if_exists=True)\n"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", code, pg_url], stderr=subprocess.PIPE)
        for _ in range(4)
    ]
    errors = [p.communicate(timeout=120)[1].decode() for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errors
    storage = open_storage(StorageSpec(pg_url, Path("unused")))
    assert [s.study_name for s in storage.get_all_studies()] == ["race"]
