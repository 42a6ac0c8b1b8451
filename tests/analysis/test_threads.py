"""BLAS thread limits that follow the work, checked through threadpoolctl's report (subprocess).

tests/conftest.py fixes ``OPENBLAS_NUM_THREADS=1`` for the session, so each check runs in a
subprocess whose environment has no thread variable (or exactly the one the check sets): there
BLAS starts with the machine's default (one thread per core) as a user's script would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_THREAD_VARIABLES = (
    "OPENBLAS_NUM_THREADS",
    "GOTO_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
)

# Wraps numpy's eigvals and eig, swashlab's Eigen decomposition (the batched paths' eig) and
# scipy's expm (used by evaluate and step_metrics) to record the BLAS thread counts
# threadpoolctl reports at the moment they run.
_PROBE = """
import json, sys, threading
import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_info

from swashlab.design.analysis import eigen, metrics
from swashlab.design.analysis.evaluation import Design, evaluate
from swashlab.design.loop.controller import ControllerParameters, ControllerStructure
from swashlab.models import thesis


def blas_threads():
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


seen = []


def recording(fn):
    def wrapper(*args, **kwargs):
        if len(seen) < 5:
            seen.append(blas_threads())
        return fn(*args, **kwargs)

    return wrapper


np.linalg.eigvals = recording(np.linalg.eigvals)
np.linalg.eig = recording(np.linalg.eig)
eigen.eig = recording(eigen.eig)
scipy.linalg.expm = recording(scipy.linalg.expm)

design = Design(
    "3mass",
    thesis(),
    ControllerStructure(sca="PI", feedback_actuator="servo"),
    ControllerParameters.default(sca_kp=1.0, sca_ki=10.0, f2_f1=0.33),
)
out = {"before": blas_threads()}


def record(name, call):
    seen.clear()
    call()
    out[name] = list(seen)
    out[name + ".after"] = blas_threads()


def step():
    metrics.step_metrics(*design.state_space().channel("x_R", "x_i"))


record("evaluate", lambda: evaluate(design))
record("step_metrics", step)
recorded, finish = threading.Event(), threading.Event()


def in_worker():  # stays alive meanwhile: threadpoolctl lets one live thread own OpenBLAS
    record("thread", lambda: evaluate(design))
    recorded.set()
    finish.wait()


worker = threading.Thread(target=in_worker)
worker.start()
recorded.wait()
record("main_after_thread", step)
finish.set()
worker.join()

from swashlab.design.analysis.batch import BatchEvaluator

batch = BatchEvaluator(design.kind, design.structure, design.params, design.controller, ["sca_kp"])
record("batch", lambda: batch.evaluate(np.array([[1.0], [2.0]])))

from swashlab.design.robustness.sweep.run import _evaluated


class Chunks:  # stands in for the sweep's engine: the BLAS threads a pool worker sees

    def evaluate(self, values):
        return blas_threads(), {}


items = iter([(k, np.zeros((1, 1))) for k in range(5)])
out["pool"] = [seen for _, (seen, _) in _evaluated(items, Chunks(), 2)]
out["pool.after"] = blas_threads()
json.dump(out, sys.stdout)
"""


def _start(**env: str) -> subprocess.Popen:
    clean = {k: v for k, v in os.environ.items() if k not in _THREAD_VARIABLES}
    return subprocess.Popen(
        [sys.executable, "-c", _PROBE],
        env={**clean, **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="module")
def probes() -> dict[str, dict]:
    """Both probes, run at once: no thread variable, and the user's ``OPENBLAS_NUM_THREADS=2``."""
    started = {"default": _start(), "explicit": _start(OPENBLAS_NUM_THREADS="2")}
    out = {}
    for name, process in started.items():
        stdout, stderr = process.communicate(timeout=120)
        assert process.returncode == 0, stderr
        out[name] = json.loads(stdout)
    return out


@pytest.fixture(scope="module")
def default_env(probes: dict[str, dict]) -> dict:
    out = probes["default"]
    if max(out["before"]) < 2:
        pytest.skip("BLAS has one thread by default here (one core): nothing to limit")
    return out


CALLS = ["evaluate", "step_metrics", "thread", "main_after_thread", "batch"]


@pytest.mark.parametrize("call", CALLS)
def test_one_at_a_time_evaluation_runs_blas_on_one_thread(default_env: dict, call: str) -> None:
    recorded = default_env[call]
    assert len(recorded) >= 1  # the probe ran inside the call
    assert all(threads == [1] for threads in recorded), recorded
    # outside the call BLAS keeps the machine's default
    assert default_env[call + ".after"] == default_env["before"]


def test_sweep_pool_owns_the_cores(default_env: dict) -> None:
    """``--threads 2``: the pool's workers use the cores, BLAS one thread each, then its default."""
    assert default_env["pool"] == [[1]] * 5
    assert default_env["pool.after"] == default_env["before"]


def test_explicit_user_setting_is_left_untouched(probes: dict[str, dict]) -> None:
    """Respected: a library whose count the user fixed by environment runs with exactly that
    count, also inside swashlab's small-matrix calls (swashlab neither lowers nor raises it)."""
    out = probes["explicit"]
    assert out["before"] == [2]
    for call in [*CALLS, "pool"]:
        assert out[call] and all(threads == [2] for threads in out[call]), (call, out[call])
        assert out[call + ".after"] == [2]


# A CLI process as `swashlab` starts it: main() runs before numpy is imported. The command
# (`kinematics`, which loads numpy) is followed by threadpoolctl's report from the same process.
_CLI_PROBE = """
import json, sys
from swashlab.design.cli import main

code = main(["kinematics", "--col", "0.001"])
from threadpoolctl import threadpool_info

threads = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
print(json.dumps({"code": code, "blas": threads}), file=sys.stderr)
"""


def _cli_blas(**env: str) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in _THREAD_VARIABLES}
    done = subprocess.run(
        [sys.executable, "-c", _CLI_PROBE],
        env={**clean, **env},
        capture_output=True,
        text=True,
        timeout=120,
    )
    return json.loads(done.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize(
    ("env", "expected"),
    [({}, [1]), ({"OMP_NUM_THREADS": "2"}, [2]), ({"OPENBLAS_NUM_THREADS": "2"}, [2])],
    ids=["no-variable", "user-OMP-2", "user-OPENBLAS-2"],
)
def test_cli_process_starts_blas_single_threaded_unless_the_user_chose(
    default_env: dict, env: dict[str, str], expected: list[int]
) -> None:
    """The whole CLI process runs one BLAS thread (its own pools use the cores), while a
    user's explicit ``OMP_NUM_THREADS`` or ``OPENBLAS_NUM_THREADS`` wins."""
    out = _cli_blas(**env)
    assert out["code"] == 0
    assert out["blas"] == expected
