"""engine.numba_target: Haswell's CPU model on AMD Zen 3 hosts, the host's elsewhere, and
never over the user's NUMBA_CPU_NAME or after numba has compiled (each case a fresh
process: numba's model is fixed per process)."""

import json
import os
import subprocess
import sys

import llvmlite.binding as llvm
import pytest

from engine.numba_target import RETUNED_HOSTS, TUNE_AS

REPORT = """
import json, os
{before}
import engine, numba
print(json.dumps({{"config": numba.config.CPU_NAME, "env": os.environ.get("NUMBA_CPU_NAME")}}))
"""


def model_after_import(before: str = "", **env) -> dict:
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_CPU_NAME"}
    environ.update(env)
    done = subprocess.run([sys.executable, "-c", REPORT.format(before=before)], env=environ,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_engine_picks_haswell_on_zen_hosts_only():
    chosen = TUNE_AS if llvm.get_host_cpu_name() in RETUNED_HOSTS else None
    assert model_after_import() == {"config": chosen, "env": chosen}


def test_the_users_model_stands():
    assert model_after_import(NUMBA_CPU_NAME="x86-64-v3") == {"config": "x86-64-v3", "env": "x86-64-v3"}


@pytest.mark.skipif(llvm.get_host_cpu_name() not in RETUNED_HOSTS, reason="a host the engine does not retune")
def test_no_change_once_numba_has_compiled():
    """The model is read when numba makes its code generator; changing it later would key
    the cache on a model the code was not compiled for."""
    compiled_first = "from numba import njit\nnjit(lambda: 1)()"
    assert model_after_import(before=compiled_first) == {"config": None, "env": None}
