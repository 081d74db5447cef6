"""The CPU model numba compiles the engine for, chosen once at engine import.

numba compiles for the host's CPU model, and with LLVM's model of AMD Zen 3 (znver3)
the kernels stepped 14-18% slower on a znver3 host than the same code compiled for
Haswell's model with the host's own instruction set, to the same bits
(docs/benchmarks.md, "Why the kernel is as it is: Haswell's CPU model on Zen 3":
settled box, N = 1e3 to 1e5). So on such hosts the
engine asks numba for Haswell's model, unless NUMBA_CPU_NAME says otherwise; every other
host (Zen 1, 2 and 4 among them: not measured) keeps its own. numba keys its on-disk
cache on the model, and the environment variable carries the choice to child processes
(the plots', workers').
"""

from __future__ import annotations

import os

#: host CPU models (LLVM's names) on which Haswell's model compiled faster kernels
RETUNED_HOSTS = frozenset({"znver3"})
TUNE_AS = "haswell"


def choose_cpu_model() -> str | None:
    """Set numba's CPU model for this process where RETUNED_HOSTS says so, if numba has
    not compiled anything yet; returns the model set, or None (the host's own)."""
    if os.environ.get("NUMBA_CPU_NAME"):
        return None
    import llvmlite.binding as llvm
    from numba.core import config
    from numba.core.registry import cpu_target

    if llvm.get_host_cpu_name() not in RETUNED_HOSTS:
        return None
    made = "_toplevel_target_context"  # numba's lazily made code generator (0.60-0.68)
    if not hasattr(type(cpu_target), made) or made in vars(cpu_target):
        return None  # numba's internals differ, or its code generator exists: too late
    os.environ["NUMBA_CPU_NAME"] = TUNE_AS
    config.CPU_NAME = TUNE_AS
    return TUNE_AS
