"""numba's first compile or cache load in a process imports numba.np.arraymath, which asks
whether a BLAS is there by importing scipy.linalg: 0.29 s of a 5.6 s `runout run` here
(docs/benchmarks.md section k), for kernels that call no BLAS. The question is answered
once, at engine import, by finding scipy.linalg instead of importing it; numba's own check
is put back at once, so a kernel that does use numba's linear algebra still imports
scipy.linalg when it is compiled. Where numba's internals differ from those of the
versions this was written against (0.60-0.68), it does nothing and numba asks as before."""

from __future__ import annotations

import importlib.util
import sys


def answer_the_blas_check_without_importing_scipy() -> bool:
    """True if numba.np.arraymath was imported here with the cheap check."""
    if "numba.np.arraymath" in sys.modules:
        return False
    try:
        import numba.np.linalg as linalg

        real = linalg.ensure_blas
    except (ImportError, AttributeError):
        return False

    def found() -> None:
        if importlib.util.find_spec("scipy.linalg") is None:
            raise ImportError("scipy 0.16+ is required for linear algebra")

    linalg.ensure_blas = found
    try:
        import numba.np.arraymath  # noqa: F401  (computes _HAVE_BLAS with found())
    finally:
        linalg.ensure_blas = real
    return True
