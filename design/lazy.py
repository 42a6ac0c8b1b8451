"""Lazy package exports, so a package can name its public surface without importing it.

A package ``__init__`` lists what it exports; each name is imported from its module on first use
(PEP 562). ``import swashlab.design`` and ``swashlab --help`` therefore stay as fast as the
modules they really need, and importing one module never drags in its package's heavy siblings
(Optuna, cvxpy, matplotlib, pyarrow).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package`` exporting ``exports`` lazily.

    ``exports`` maps each exported name to the module that defines it, relative to ``package``
    (``".loop.design"``) or absolute. A name is imported once and then cached in the package.
    """
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports})

    return __getattr__, __dir__
