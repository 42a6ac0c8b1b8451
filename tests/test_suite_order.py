"""The suite's order and xdist work units (tests/conftest.py): the heaviest modules first, each
module's tests together and in order, and the tests sharing a fixture wider than a test in one
``xdist_group`` (one worker computes it once), while the per-worker fixtures group nothing."""

from pathlib import Path

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).with_name("conftest.py")

SHARED = """
import pytest

@pytest.fixture(scope="module")
def run():
    return 1

@pytest.fixture
def cheap():
    return 2

def test_a(run):
    assert run == 1

def test_b(cheap):
    assert cheap == 2

def test_c(run, cheap):
    assert run + cheap == 3
"""
LIGHT = """
def test_x():
    pass

def test_y(postgres_like):
    pass
"""
PER_WORKER = """
import pytest

@pytest.fixture(scope="session")
def postgres():
    return "server"

@pytest.fixture
def postgres_like(postgres):
    return postgres
"""


def test_heavy_modules_first_and_tests_sharing_a_fixture_grouped(pytester):
    pytester.makeconftest(CONFTEST.read_text(encoding="utf-8"))
    for folder in ("analysis", "optimise"):
        (pytester.path / "tests" / folder).mkdir(parents=True)
    (pytester.path / "tests" / "conftest.py").write_text(PER_WORKER)  # baseid "tests", as here
    (pytester.path / "tests" / "analysis" / "test_light.py").write_text(LIGHT)
    # a module the conftest lists as the heaviest, collected after the light one by name
    (pytester.path / "tests" / "optimise" / "test_robust.py").write_text(SHARED)
    # importlib: this process may have imported the real tests/optimise/test_robust.py already
    recorder = pytester.inline_run("--collect-only", "-p", "xdist", "--import-mode=importlib")
    items = recorder.getcall("pytest_collection_finish").session.items  # in the final order
    order = [item.nodeid for item in items]
    assert order == [
        "tests/optimise/test_robust.py::test_a",
        "tests/optimise/test_robust.py::test_b",
        "tests/optimise/test_robust.py::test_c",
        "tests/analysis/test_light.py::test_x",
        "tests/analysis/test_light.py::test_y",
    ]
    groups = {item.name: [m.args[0] for m in item.iter_markers("xdist_group")] for item in items}
    shared = ["tests/optimise/test_robust.py::run"]
    assert groups == {"test_a": shared, "test_b": [], "test_c": shared, "test_x": [], "test_y": []}
