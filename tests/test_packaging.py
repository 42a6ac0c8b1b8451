"""The installable package: one namespace, a console script, and the shape of the code inside.

The layer rule: ``design/``'s packages form a pipeline, and an import may only point down it (or
stay in its own package); ``models/`` imports nothing from ``design/``. Every module says what it
exports with ``__all__``, and no module imports another's name that is not in it. Each check reads
the source (every ``import``, at module level or inside a function, absolute or relative), so a
hidden import cannot slip past.
"""

import ast
import importlib
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOPS = {"models": "swashlab.models", "design": "swashlab.design"}

# design/'s packages in pipeline order; a module may import from its own package or one before it.
# Modules directly in design/ (records.py, lazy.py) are the base layer; ``swashlab.design`` itself
# (the facade of design/__init__.py) is the top, imported by no module of design/.
LAYERS = (
    "loop",
    "analysis",
    "optimise",
    "identify",
    "study",
    "gaintable",
    "robustness",
    "verify",
    "report",
    "cli",
)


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
    for init in (ROOT / "design").rglob("__init__.py"):  # every package, listed in pyproject
        assert f"swashlab/{init.relative_to(ROOT).as_posix()}" in names, init
    assert "swashlab/design/robustness/sweep/run.py" in names
    if shutil.which("c++"):  # the optional extension, built where a C++ compiler is
        solver = "swashlab/design/analysis/_eigen_solver"
        assert any(n.startswith(solver) and n.endswith(".so") for n in names), names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "swashlab = swashlab.design.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def _sources() -> list[Path]:
    return sorted(p for top in TOPS for p in (ROOT / top).rglob("*.py"))


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = [TOPS[rel.parts[0]], *rel.parts[1:]]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> Iterator[tuple[int, str, str | None]]:
    """(line, absolute module, imported name or None) of every import statement in ``path``."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    return _imports_in(path.read_text(encoding="utf-8"), package)


def _imports_in(source: str, package: str) -> Iterator[tuple[int, str, str | None]]:
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            target = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, *([node.module] if node.module else [])])
            for alias in node.names:
                yield node.lineno, target, alias.name


def _layer(module: str) -> int:
    """Position of ``module`` in the pipeline: 0 the base layer, len(LAYERS) + 1 the facade."""
    parts = module.split(".")
    if len(parts) == 2:
        return len(LAYERS) + 1
    if parts[2] in LAYERS:
        return LAYERS.index(parts[2]) + 1
    if (ROOT / "design" / f"{parts[2]}.py").is_file():
        return 0
    raise AssertionError(f"{module}: a package of design/ missing from LAYERS in {__file__}")


def _arrows() -> Iterator[tuple[Path, int, str, str]]:
    """(file, line, importing module, imported swashlab module) of every swashlab import."""
    for path in _sources():
        for line, target, name in _imports(path):
            if target == "swashlab" and name:  # `from swashlab import design`
                target = f"swashlab.{name}"
            if target.split(".")[0] == "swashlab":
                yield path, line, _module_name(path), target


def test_the_import_scan_sees_every_kind_of_import():
    # Each form the checks below rely on: module level, inside a function, relative.
    source = (
        "import swashlab.design.cli.output\n"
        "from ..cli import common\n"
        "from . import document\n"
        "def f():\n"
        "    from swashlab.design.study.run import run_study\n"
    )
    found = {(t, n) for _, t, n in _imports_in(source, "swashlab.design.report")}
    assert found == {
        ("swashlab.design.cli.output", None),
        ("swashlab.design.cli", "common"),
        ("swashlab.design.report", "document"),
        ("swashlab.design.study.run", "run_study"),
    }
    assert _layer("swashlab.design.cli.output") > _layer("swashlab.design.report.figures")
    assert _layer("swashlab.design.records") == 0 < _layer("swashlab.design.loop.design")
    assert _layer("swashlab.design") > _layer("swashlab.design.cli")


def test_models_never_import_design():
    # Dependencies point one way: design/ uses models/, never the reverse.
    wrong = [
        f"{path.relative_to(ROOT)}:{line} imports {target}"
        for path, line, module, target in _arrows()
        if module.startswith("swashlab.models") and not target.startswith("swashlab.models")
    ]
    assert not wrong, wrong


def test_design_imports_only_point_down_the_pipeline():
    wrong = [
        f"{path.relative_to(ROOT)}:{line} ({module}) imports {target}, a later stage"
        for path, line, module, target in _arrows()
        if module.startswith("swashlab.design")
        and target.startswith("swashlab.design")
        and _layer(target) > _layer(module)
    ]
    assert not wrong, "\n".join(wrong)


def _declared_all(path: Path) -> list[str] | None:
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            return list(ast.literal_eval(node.value))
    return None


def test_every_module_has_a_docstring_and_declares_all():
    missing = []
    for path in _sources():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        doc = ast.get_docstring(tree)
        if not doc or doc.strip() == "TODO":
            missing.append(f"{path.relative_to(ROOT)}: no module docstring")
        if _declared_all(path) is None:
            missing.append(f"{path.relative_to(ROOT)}: no __all__")
    assert not missing, "\n".join(missing)


def test_nothing_imports_a_name_outside_its_modules_all():
    exports = {_module_name(p): _declared_all(p) or [] for p in _sources()}
    wrong = []
    for path in _sources():
        for line, target, name in _imports(path):
            if target not in exports or name is None or name == "*":
                continue
            if name not in exports[target] and f"{target}.{name}" not in exports:
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {name} from {target}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("package", ["swashlab.models", "swashlab.design"])
def test_every_exported_name_exists(package):
    # __all__ is a promise: each name resolves (a lazy export is imported on the spot).
    for path in _sources():
        module = _module_name(path)
        if module.startswith(package) and not module.endswith("__main__"):
            imported = importlib.import_module(module)
            for name in imported.__all__:
                assert getattr(imported, name, None) is not None, f"{module}.{name}"
                # A package's export named like one of its modules would be shadowed by it.
                shadowing = path.parent / f"{name}.py", path.parent / name / "__init__.py"
                if path.name == "__init__.py" and any(p.is_file() for p in shadowing):
                    assert isinstance(getattr(imported, name), type(sys)), f"{module}.{name}"


def test_importing_swashlab_design_pulls_in_no_heavy_library():
    # The facade exports lazily: `import swashlab.design` (and the CLI's start) stay light.
    code = (
        "import sys, swashlab.design as d; d.__all__; "
        "print(sorted(m for m in ('optuna', 'cvxpy', 'matplotlib', 'pyarrow', 'casadi') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
