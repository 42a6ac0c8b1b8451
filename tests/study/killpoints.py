"""Kill ``swashlab study run`` with SIGKILL at chosen storage writes, resume it, and report.

Run as a script (``python tests/study/killpoints.py RUNS``, RUNS a JSON list of ``[study file,
k, mode]``): it imports swashlab once, then for each run forks a child that runs ``study run``
on the file and sends itself SIGKILL at its ``k``-th storage write (``mode`` "before" the write,
"after" it, or "torn": half of the journal line written, under the lock, then killed; ``k`` 0:
never, the run goes to its end). Forking keeps one run's start-up at a fraction of a second,
so a 20-kill sequence fits in a test; the kill is a real ``kill -9`` of a real process at a
point that a seed picks, so a failure replays exactly. One JSON line per run on stdout: how
it ended, the write it died in, the time to its first storage write (a stall on a dead lock
shows here) and the study's trial states after it.
"""

from __future__ import annotations

import collections
import json
import os
import signal
import sys
import time
from pathlib import Path

__all__ = ["WRITES", "main"]

WRITES = (
    "create_new_trial",
    "set_trial_param",
    "set_trial_state_values",
    "set_trial_user_attr",
    "set_trial_system_attr",
    "set_study_user_attr",
    "set_study_system_attr",
)
"""The RDB storage's writing methods (the journal's one: ``JournalFileBackend.append_logs``)."""

_state: dict = {"count": 0, "at": 0, "mode": "after", "pipe": -1, "first": None, "t0": 0.0}


def _report(text: str) -> None:
    os.write(_state["pipe"], (text + "\n").encode())


def _die(where: str) -> None:
    _report(json.dumps({"killed_in": where, "mode": _state["mode"]}))
    os.kill(os.getpid(), signal.SIGKILL)


def _counted(where: str, before, write, after) -> object:
    _state["count"] += 1
    k = _state["count"]
    if k == _state["at"]:
        before()
    out = write()
    if _state["first"] is None:
        _state["first"] = time.monotonic() - _state["t0"]
        _report(json.dumps({"first_write_s": _state["first"]}))
    if k == _state["at"]:
        after()
    return out


def _install() -> None:
    from optuna.storages._rdb.storage import RDBStorage
    from optuna.storages.journal import _file

    backend = _file.JournalFileBackend
    append = backend.append_logs

    def append_logs(self, logs):
        def before():
            if _state["mode"] == "before":
                _die("append_logs")
            if _state["mode"] == "torn":  # half a line, as a writer killed mid-write leaves it
                self._lock.acquire()
                line = json.dumps(logs[0]).encode()
                with open(self._file_path, "ab") as f:
                    f.write(line[: len(line) // 2])
                _die("append_logs")

        return _counted(
            "append_logs", before, lambda: append(self, logs), lambda: _die("append_logs")
        )

    backend.append_logs = append_logs
    for name in WRITES:
        method = getattr(RDBStorage, name)

        def wrapped(self, *args, _method=method, _name=name, **kwargs):
            def before():
                if _state["mode"] != "after":
                    _die(_name)

            return _counted(
                _name, before, lambda: _method(self, *args, **kwargs), lambda: _die(_name)
            )

        setattr(RDBStorage, name, wrapped)


def _child(study: Path, at: int, mode: str, pipe: int) -> None:
    from swashlab.design import cli

    _state.update(count=0, at=at, mode=mode, pipe=pipe, first=None, t0=time.monotonic())
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        code = cli.main(["study", "run", str(study), "--no-progress"])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    _report(json.dumps({"writes": _state["count"]}))
    os._exit(code or 0)


def _states(study: Path, before: int = -1) -> dict:
    """The study's trial states now (the search budget's; the IPOPT trial left out), the highest
    trial number, and of the RUNNING trials numbered above ``before`` (the last run's, left by
    its kill): how many (``mid_batch``), and how many were being asked or told (``mid_trial``:
    a parameter missing, or a new trial's user attributes partly written)."""
    import optuna

    from swashlab.design.optimise.storage import StorageSpec, open_storage
    from swashlab.design.study.schema import load_study

    spec_study = load_study(study)
    spec = StorageSpec(spec_study.study.storage, spec_study.journal_path)
    storage = open_storage(spec)
    try:
        trials = optuna.load_study(study_name=spec_study.study.name, storage=storage).get_trials()
    except KeyError:
        trials = []
    finally:
        engine = getattr(getattr(storage, "_backend", storage), "engine", None)
        if engine is not None:
            engine.dispose()
    searched = [t for t in trials if t.user_attrs.get("source") != "ipopt"]
    running = [t for t in searched if t.state.name == "RUNNING" and t.number > before]
    fresh = [t for t in running if "failed_trial" not in t.system_attrs]  # retries inherit attrs
    return {
        "states": dict(collections.Counter(t.state.name for t in searched)),
        "last_number": max((t.number for t in trials), default=-1),
        "mid_batch": len(running),
        "mid_trial": sum(len(t.params) < 2 for t in running)
        + sum(bool(t.user_attrs) for t in fresh),
    }


def run(study: Path, at: int, mode: str) -> dict:
    """One child run of ``study run`` killed at write ``at`` (0: never); what happened."""
    before = _states(study)["last_number"]
    r, w = os.pipe()
    started = time.monotonic()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        _child(study, at, mode, w)
    os.close(w)
    _, status = os.waitpid(pid, 0)
    seconds = time.monotonic() - started
    with os.fdopen(r) as f:
        reports = [json.loads(line) for line in f.read().splitlines() if line]
    out: dict = {"at": at, "mode": mode, "seconds": seconds}
    for report in reports:
        out.update(report)
    if os.WIFSIGNALED(status):
        out["end"] = f"signal {os.WTERMSIG(status)}"
    else:
        out["end"] = f"exit {os.WEXITSTATUS(status)}"
    out.update(_states(study, before))
    return out


def main(argv: list[str]) -> None:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    runs = json.loads(argv[0])
    # imported once, before the forks
    import swashlab.design.cli.study
    import swashlab.design.optimise.search
    import swashlab.design.study.run  # noqa: F401

    _install()
    for study, at, mode in runs:
        print(json.dumps(run(Path(study), int(at), mode)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
