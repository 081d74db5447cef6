"""cost.compile_time_s counts the kernels' compilation where it happens (issue 31): numba
compiles a kernel at its first call, inside the first step, not where the pipeline loads
the kernels, so a cold run reported 0.54 s for about 35 s of compiling."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from numba import njit

from runout.compile_clock import counting_compilation

from .scenes import tiny


def test_the_clock_counts_a_compilation_inside_it_and_not_a_call_of_compiled_code():
    @njit
    def twice(x):
        return 2.0 * x

    with counting_compilation() as outer:
        with counting_compilation() as clock:
            twice(1.0)
        compiled = clock.seconds
        twice(2.0)  # compiled already: no event
    assert compiled > 0.0 and outer.seconds == pytest.approx(compiled, rel=0.5)
    with counting_compilation() as idle:
        twice(3.0)
    assert idle.seconds == 0.0


@pytest.mark.slow
def test_a_run_on_a_cold_kernel_cache_reports_its_compiling(tmp_path):
    """A frictionless tiny column with a kernel cache of its own: compile_time_s holds most of
    the time the cold run takes beyond the same request run again from the cache it filled,
    which reports a fraction of it."""
    body = tiny(outputs=["runout"])
    for mode in ("tangential", "rolling", "torsion"):
        body["scene"]["contact"].pop(mode)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(body))
    env = dict(os.environ, RUNOUT_CACHE_DIR=str(tmp_path / "cache"), RUNOUT_SETTLED_CACHE_DIR="off")

    def run(name):
        subprocess.run([sys.executable, "-m", "runout.cli", "run", str(scene), "--out", str(tmp_path / name),
                        "--quiet"], env=env, check=True, cwd=Path(__file__).resolve().parents[2])
        return json.loads((tmp_path / name / "result.json").read_text())["cost"]

    cold, warm = run("cold"), run("warm")
    extra = cold["wall_time_s"] - warm["wall_time_s"]  # what the cold run spent compiling, and more
    assert extra > 0.0 and cold["compile_time_s"] <= cold["wall_time_s"]
    assert cold["compile_time_s"] >= 0.5 * extra  # it counts most of it (the load alone: a tenth or less)
    assert warm["compile_time_s"] < 0.25 * cold["compile_time_s"]
