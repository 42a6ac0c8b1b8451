"""The study tests' shared reference run."""

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def uninterrupted_study(tmp_path_factory) -> Path:
    """test_workers' small 2-mass study (96 trials, journal file) run to its end by one
    ``swashlab study run`` process: its folder, the reference of the worker and kill tests
    (computed once; tests/conftest.py hands its tests to one xdist worker)."""
    from test_workers import finish, swashlab, write_study

    folder = tmp_path_factory.mktemp("uninterrupted")
    finish(swashlab("study", "run", str(write_study(folder, trials=96)), "--no-progress"))
    return folder
