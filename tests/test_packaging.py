"""The installable package: one namespace, no bare top-level packages, a console script."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_installs_everything_under_swashlab(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = tmp_path.glob("swashlab-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top <= {"swashlab", *(t for t in top if t.endswith(".dist-info"))}, top
    assert "swashlab/models/plants.py" in names and "swashlab/design/cli/__init__.py" in names
    assert "swashlab/design/sweep/__init__.py" in names and "swashlab/design/sweep/run.py" in names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "swashlab = swashlab.design.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_models_never_import_design():
    # Dependencies point one way: design/ uses models/, never the reverse.
    import re

    pattern = re.compile(r"^\s*(from|import)\s+(swashlab\.design|design)\b|^\s*from\s+\.\.", re.M)
    for path in (ROOT / "models").glob("*.py"):
        assert not pattern.search(path.read_text(encoding="utf-8")), path
