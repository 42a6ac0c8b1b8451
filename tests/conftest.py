"""Test-session settings."""

import os

# The linear algebra here is small (n <= 20): BLAS threads only compete for the two cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
