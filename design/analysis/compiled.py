"""CasADi functions compiled to C and evaluated on many rows of a numpy array at once.

``Function.map`` of an interpreted SX function spends most of its time converting between numpy
and CasADi's ``DM`` (about 30 µs per sample for the 13-state 3-mass closed loop, whose matrices
take only 288 instructions). :func:`batch_function` generates C for a one-input, one-output
function, appends a loop over the rows, compiles it once with the system C compiler (``$CC``,
else ``cc``) into a shared library cached under ``~/.cache/swashlab/compiled`` (keyed by the
sha256 of the code and the compiler command; ``$SWASHLAB_CACHE_DIR`` overrides the folder) and
calls it through :mod:`ctypes` on the numpy buffers. Without a compiler (or with
``SWASHLAB_NO_COMPILE=1``) it falls back to the interpreted ``Function.map``; the two agree to
rounding, which is checked when the library is loaded.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["BatchFunction", "batch_function", "cache_dir", "load_library"]

_FLAGS = ("-O2", "-fPIC", "-shared")
_DRIVER = """

/* swashlab: evaluate {name} on n rows of a row-major (n x {n_in}) array */
CASADI_SYMBOL_EXPORT int {name}_rows(long long n, const casadi_real* x, casadi_real* y) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  long long i;
  for (i = 0; i < n; ++i) {{
    arg[0] = x + i * {n_in};
    res[0] = y + i * {n_out};
    if ({name}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""


def cache_dir() -> Path:
    """Where compiled libraries are kept: ``$SWASHLAB_CACHE_DIR``, else the user cache dir."""
    if os.environ.get("SWASHLAB_CACHE_DIR"):
        return Path(os.environ["SWASHLAB_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "swashlab" / "compiled"


class BatchFunction:
    """``f(x)`` for each row of ``x`` (N × n_in) -> (N × n_out), compiled when possible.

    Attributes
    ----------
    compiled : bool
        True when the rows are evaluated by the compiled library.
    reason : str
        Why the interpreted fallback is used ("" when compiled).
    library : Path | None
        The shared library in use.
    """

    def __init__(
        self, fn: ca.Function, *, compile: bool = True, check: np.ndarray | None = None
    ) -> None:
        if fn.n_in() != 1 or fn.n_out() != 1:
            raise ValueError(f"{fn.name()}: expected one input and one output")
        if not (fn.sparsity_in(0).is_dense() and fn.sparsity_out(0).is_dense()):
            raise ValueError(f"{fn.name()}: input and output must be dense (use ca.densify)")
        self.fn = fn
        self.n_in = fn.numel_in(0)
        self.n_out = fn.numel_out(0)
        self.compiled = False
        self.reason = "not requested"
        self.library: Path | None = None
        self._rows = None
        self._maps: dict[int, ca.Function] = {}
        self._check = np.linspace(0.5, 1.5, self.n_in) if check is None else np.asarray(check)
        if compile:
            self._try_compile()

    # --- evaluation -------------------------------------------------------------------------
    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
        if x.shape[1] != self.n_in:
            raise ValueError(f"{self.fn.name()}: expected {self.n_in} columns, got {x.shape[1]}")
        if self._rows is None:
            return self.interpreted(x)
        y = np.empty((x.shape[0], self.n_out))
        status = self._rows(
            ctypes.c_longlong(x.shape[0]),
            x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            y.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
        )
        if status:
            raise RuntimeError(f"{self.fn.name()}: the compiled function failed")
        return y

    def interpreted(self, x: np.ndarray) -> np.ndarray:
        """The same rows through CasADi's interpreter (``Function.map``)."""
        n = x.shape[0]
        if n not in self._maps:
            self._maps = {n: self.fn.map(n)}  # keep one: a map per size is cheap to rebuild
        return np.asarray(self._maps[n](x.T), dtype=float).T.reshape(n, self.n_out)

    # --- compilation ------------------------------------------------------------------------
    def _try_compile(self) -> None:
        if os.environ.get("SWASHLAB_NO_COMPILE"):
            self.reason = "SWASHLAB_NO_COMPILE is set"
            return
        compiler = shlex.split(os.environ.get("CC", "cc"))
        if not compiler or shutil.which(compiler[0]) is None:
            self.reason = f"no C compiler ({os.environ.get('CC', 'cc')!r} not found)"
            return
        name = self.fn.name()
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(self.fn)
        code = gen.dump() + _DRIVER.format(
            name=name,
            n_in=self.n_in,
            n_out=self.n_out,
            sz_arg=max(1, self.fn.sz_arg()),
            sz_res=max(1, self.fn.sz_res()),
            sz_iw=max(1, self.fn.sz_iw()),
            sz_w=max(1, self.fn.sz_w()),
        )
        command = [*compiler, *_FLAGS]
        key = hashlib.sha256((code + "\0" + " ".join(command)).encode()).hexdigest()[:24]
        try:
            path = self._build(code, command, f"{name}-{key}")
            lib = ctypes.CDLL(str(path))
        except (OSError, subprocess.SubprocessError) as exc:
            self.reason = f"compilation failed ({' '.join(str(exc).split())[:200]})"
            return
        rows = getattr(lib, f"{name}_rows")
        rows.restype = ctypes.c_int
        rows.argtypes = [
            ctypes.c_longlong,
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_double),
        ]
        self._rows, self.library = rows, path
        if not self._agrees():
            self._rows, self.library = None, None
            self.reason = "the compiled library disagreed with the interpreter"
            return
        self.compiled, self.reason = True, ""

    def _agrees(self) -> bool:
        x = np.asarray(self._check, dtype=float).reshape(1, self.n_in)
        fast, slow = self(x), self.interpreted(x)
        finite = np.abs(slow[np.isfinite(slow)])
        atol = 1e-12 * (finite.max() if finite.size else 0.0)
        return bool(np.allclose(fast, slow, rtol=1e-12, atol=atol, equal_nan=True))

    @staticmethod
    def _build(code: str, command: list[str], stem: str) -> Path:
        """The cached library for ``code``, compiled (atomically) if missing."""
        folder = cache_dir()
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            folder = Path(tempfile.gettempdir()) / "swashlab-compiled"
            folder.mkdir(parents=True, exist_ok=True)
        target = folder / f"{stem}.so"
        if target.exists():
            return target
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            source = Path(tmp) / f"{stem}.c"
            source.write_text(code, encoding="utf-8")
            built = Path(tmp) / f"{stem}.so"
            subprocess.run(
                [*command, "-o", str(built), str(source), "-lm"],
                check=True,
                capture_output=True,
                timeout=300,
            )
            os.replace(built, target)
        return target


def load_library(code: str, stem: str, flags: tuple[str, ...]) -> tuple[ctypes.CDLL | None, str]:
    """Plain C ``code`` compiled once with ``flags`` (cached as ``compiled/<stem>-<sha>.so``).

    Returns the loaded library and ``""``, or ``None`` and the reason (``SWASHLAB_NO_COMPILE``,
    no compiler, a failed build), so that callers fall back to their numpy path.
    """
    if os.environ.get("SWASHLAB_NO_COMPILE"):
        return None, "SWASHLAB_NO_COMPILE is set"
    compiler = shlex.split(os.environ.get("CC", "cc"))
    if not compiler or shutil.which(compiler[0]) is None:
        return None, f"no C compiler ({os.environ.get('CC', 'cc')!r} not found)"
    command = [*compiler, *flags]
    key = hashlib.sha256((code + "\0" + " ".join(command)).encode()).hexdigest()[:24]
    try:
        return ctypes.CDLL(str(BatchFunction._build(code, command, f"{stem}-{key}"))), ""
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"compilation failed ({' '.join(str(exc).split())[:200]})"


def batch_function(
    fn: ca.Function, *, compile: bool = True, check: np.ndarray | None = None
) -> BatchFunction:
    """``fn`` (one dense input, one dense output) as a row-wise batch function.

    ``check`` is an input row at which the compiled library must agree with the interpreter.
    """
    return BatchFunction(fn, compile=compile, check=check)
