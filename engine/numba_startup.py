"""Two questions numba's first compile or cache load in a process asks, answered cheaply at
engine import, for kernels that need neither answer:

- numba.np.arraymath asks whether a BLAS is there by importing scipy.linalg: 0.29 s of a
  5.6 s `runout run`
  (docs/benchmarks.md, "Why the product path is as it is: numba's BLAS and CFFI questions").
  It is answered by finding
  scipy.linalg instead of importing it; numba's own check is put back at once, so a kernel
  that does use numba's linear algebra still imports scipy.linalg when it is compiled.
- numba.core.typing.cffi_utils asks whether CFFI is there by importing cffi and making an
  FFI (which imports pycparser): 16-29 ms (the same section), where cffi is installed (a
  dependency of cryptography). It is answered "no" by hiding cffi while numba imports that
  module: the engine's kernels call no CFFI function, and cffi itself imports as before.

Where numba's internals differ from those of the versions this was written against
(0.60-0.68), or numba has asked already, nothing is done and numba asks as before."""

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


def leave_out_numbas_cffi_support() -> bool:
    """True if numba's CFFI support was set up here, as absent, without importing cffi."""
    if "cffi" in sys.modules or "numba.core.typing.cffi_utils" in sys.modules:
        return False  # imported already: nothing left to save
    sys.modules["cffi"] = None  # `import cffi` raises ImportError while this is there
    try:
        from numba.core.typing import cffi_utils
    except ImportError:
        return False
    finally:
        if sys.modules.get("cffi", 0) is None:
            del sys.modules["cffi"]
    return not cffi_utils.SUPPORTED
