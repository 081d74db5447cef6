"""The engine's answers to numba's BLAS and CFFI questions (engine.numba_startup): no
scipy.linalg import for kernels that need no BLAS, the same answer numba's own check gives,
and numba's linear algebra still working; no cffi import, and cffi still importable. Fresh
interpreters, since this test process has long imported all of them."""

import subprocess
import sys

import pytest


def fresh(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout


def test_a_kernel_loads_without_importing_scipy_linalg():
    out = fresh(
        "import sys, numpy as np, engine\n"
        "from engine.observables import runout\n"
        "pos = np.array([[0.01, 0.01, 0.01], [0.01, 0.03, 0.01]])\n"
        "runout.connected_front(pos, np.array([0.01, 0.01]), 1e-3)\n"
        "import numba.np.arraymath as a\n"
        "print('scipy.linalg' in sys.modules, a._HAVE_BLAS)\n")
    assert out.split() == ["False", "True"]


def test_numbas_own_check_gives_the_same_answer_and_dot_still_uses_it():
    real = fresh("import numba.np.arraymath as a; print(a._HAVE_BLAS)")
    out = fresh(
        "import sys, numpy as np, engine\n"
        "from numba import njit\n"
        "dot = njit(lambda a, b: np.dot(a, b))\n"
        "a = np.arange(12.0).reshape(3, 4); b = np.ones((4, 2))\n"
        "print(bool(np.array_equal(dot(a, b), a @ b)), 'scipy.linalg' in sys.modules)\n")
    assert real.strip() == "True"
    assert out.split() == ["True", "True"]  # numba's matrix product imported scipy.linalg itself


def test_nothing_is_done_when_numba_has_already_answered():
    out = fresh("import numba.np.arraymath, engine.numba_startup as s; "
                "print(s.answer_the_blas_check_without_importing_scipy())")
    assert out.strip() == "False"


def test_numbas_cffi_support_is_set_up_without_importing_cffi_which_still_imports():
    pytest.importorskip("cffi")
    out = fresh(
        "import sys, numpy as np, engine\n"
        "from engine.observables import runout\n"
        "pos = np.array([[0.01, 0.01, 0.01], [0.01, 0.03, 0.01]])\n"
        "runout.connected_front(pos, np.array([0.01, 0.01]), 1e-3)\n"
        "import numba.core.typing.cffi_utils as c\n"
        "print('cffi' in sys.modules, c.SUPPORTED)\n"
        "import cffi\n"
        "print(cffi.FFI().sizeof('int'))\n")
    assert out.split() == ["False", "False", "4"]


def test_cffi_imported_before_the_engine_keeps_numbas_cffi_support():
    pytest.importorskip("cffi")
    out = fresh("import cffi, engine, engine.numba_startup as s, numba.core.typing.cffi_utils as c; "
                "print(c.SUPPORTED, s.leave_out_numbas_cffi_support())")
    assert out.split() == ["True", "False"]
