"""The one compiled extension: the batched eigen-solver (design/analysis/_eigen_solver.cpp).

Everything else is declared in pyproject.toml. The Eigen headers come from the cmeel-eigen
build requirement (or ``$SWASHLAB_EIGEN_INCLUDE``); the extension is optional: without a C++
compiler the install goes on and swashlab uses numpy.linalg.eig (design/analysis/eigen.py).
"""

import importlib.metadata
import os
from pathlib import Path

from setuptools import Extension, setup


def eigen_include() -> list[str]:
    """The folder holding ``Eigen/Eigenvalues``, as a one-item list (empty when none)."""
    if os.environ.get("SWASHLAB_EIGEN_INCLUDE"):
        return [os.environ["SWASHLAB_EIGEN_INCLUDE"]]
    try:
        for file in importlib.metadata.files("cmeel-eigen") or ():
            if file.name == "Eigenvalues" and file.parent.name == "Eigen":
                return [str(Path(str(file.locate())).parent.parent)]
    except importlib.metadata.PackageNotFoundError:
        pass
    return [p for p in ("/usr/include/eigen3",) if Path(p, "Eigen", "Eigenvalues").is_file()]


setup(
    ext_modules=[
        Extension(
            "swashlab.design.analysis._eigen_solver",
            sources=["design/analysis/_eigen_solver.cpp"],
            include_dirs=eigen_include(),
            language="c++",
            extra_compile_args=[
                "-O3",
                "-g0",
                "-fno-wrapv",
                "-DEIGEN_NO_DEBUG",
                "-DEIGEN_DONT_PARALLELIZE",
            ],
            optional=True,
        )
    ]
)
