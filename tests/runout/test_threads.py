"""Who decides a run's threads (runout.cores), RUNOUT_THREADS, and what result.json says."""

import os

import numba
import pytest

from api_schemas import SimulationRequest
from runout import cores, settled_cache
from runout.pipeline import run_request
from runout.plan import plan
from service.cost import thread_speed

from .scenes import tiny

LARGE = cores.THREADED_MIN_PARTICLES


@pytest.fixture
def two_cores(monkeypatch):
    monkeypatch.setattr(cores, "available_cores", lambda: 2)
    monkeypatch.delenv(cores.THREADS_ENV, raising=False)
    monkeypatch.delenv(cores.FREE_CORES_ENV, raising=False)


def test_a_small_scene_takes_one_thread_and_a_large_one_every_free_core(two_cores):
    assert cores.engine_threads(500) == 1
    assert cores.engine_threads(LARGE - 1) == 1
    assert cores.engine_threads(LARGE) == 2
    assert cores.engine_threads(10 * LARGE, free_cores=1) == 1
    assert cores.engine_threads(10 * LARGE, free_cores=8) == 2
    # the kernel follows the size and the threads, for speed only: both give the same bits
    assert not cores.threaded_kernel(500, 1)
    assert cores.threaded_kernel(500, 2)
    assert not cores.threaded_kernel(LARGE, 1) and cores.threaded_kernel(LARGE, 2)


def test_runout_threads_overrides_the_choice_up_to_the_cores(two_cores, monkeypatch):
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    assert cores.engine_threads(500) == 2
    monkeypatch.setenv(cores.THREADS_ENV, "1")
    assert cores.engine_threads(10 * LARGE) == 1
    monkeypatch.setenv(cores.THREADS_ENV, "16")
    assert cores.engine_threads(500) == 2
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(cores.THREADS_ENV, bad)
        with pytest.raises(ValueError, match=cores.THREADS_ENV):
            cores.engine_threads(500)


def test_the_cost_estimate_knows_the_threads(two_cores, monkeypatch):
    assert thread_speed(500) == (1.0, 1.0)
    expected, worst = thread_speed(LARGE)
    assert expected == cores.THREADED_SPEED[2] > 1.0 and worst == min(1.0, cores.THREADED_SPEED[1])
    monkeypatch.setenv(cores.THREADS_ENV, "1")
    assert thread_speed(LARGE) == (1.0, 1.0)  # one thread: the serial kernel, the same bits


def test_the_settled_cache_has_one_address_for_every_kernel_and_thread_count(two_cores, monkeypatch):
    """The serial and the threaded kernel settle a column to the same bits, so a packing
    settled on one thread serves a run on two."""
    request = SimulationRequest.model_validate(tiny())
    p = plan(request)
    one = settled_cache.key(request, p, 1)
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    assert settled_cache.key(request, p, 1) == one != settled_cache.key(request, p, 2)


def test_result_json_says_the_threads_that_ran(tmp_path, monkeypatch):
    request = SimulationRequest.model_validate(tiny(outputs=["runout"]))
    monkeypatch.delenv(cores.THREADS_ENV, raising=False)
    serial = run_request(request, tmp_path / "serial", write_files=False)
    assert serial["cost"]["threads"] == 1
    assert serial["numerics"]["kernel_variant"] == "SRT"
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    threaded = run_request(request, tmp_path / "threaded", write_files=False)
    assert threaded["cost"]["threads"] == min(2, cores.available_cores(), numba.config.NUMBA_NUM_THREADS)
    assert threaded["numerics"]["kernel_variant"] == "SRT+threaded"
    # one answer for any thread count (issue 29): the threaded kernel's bits are the serial one's
    for key in ("runout", "column", "contact"):
        assert threaded[key] == serial[key], key


def test_runout_run_threads_flag(tmp_path, monkeypatch):
    import json

    from runout.interfaces.cli import main

    monkeypatch.delenv(cores.THREADS_ENV, raising=False)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(tiny(outputs=["runout"])))
    assert main(["run", str(scene), "--out", str(tmp_path / "o"), "--quiet", "--threads", "2"]) == 0
    result = json.loads((tmp_path / "o" / "result.json").read_text())
    assert result["cost"]["threads"] == min(2, cores.available_cores(), numba.config.NUMBA_NUM_THREADS)
    assert cores.THREADS_ENV not in os.environ  # the flag is the command's, not the caller's
    monkeypatch.setenv(cores.THREADS_ENV, "1")
    assert main(["run", str(scene), "--out", str(tmp_path / "p"), "--quiet", "--threads", "2"]) == 0
    assert os.environ[cores.THREADS_ENV] == "1"


def test_the_worker_memory_counts_the_threaded_kernels_arrays(two_cores, monkeypatch):
    from runout.footprint import THREADED_BYTES_PER_PARTICLE, footprint

    request = SimulationRequest.model_validate(tiny())
    p = plan(request)
    serial = footprint(request, p).worker_memory_bytes
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    threaded = footprint(request, p).worker_memory_bytes
    assert threaded - serial == THREADED_BYTES_PER_PARTICLE * p.particle_count


def test_a_pool_process_shares_the_cores(two_cores, monkeypatch):
    monkeypatch.setenv(cores.FREE_CORES_ENV, "1")  # as runout.ensemble's pool sets it
    assert cores.engine_threads(10 * LARGE) == 1
    assert cores.engine_threads(500) == 1
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    assert cores.engine_threads(10 * LARGE) == 2


@pytest.mark.slow
def test_a_column_of_three_blocks_gives_the_same_result_on_one_and_two_threads(tmp_path, monkeypatch):
    """Issue 29: fill, settle, release and collapse of a column larger than two kernel blocks
    (pairs cross blocks), on the serial kernel and on the threaded one with two threads: the
    same result.json, timings and thread counts aside."""
    from .scenes import without_timings

    body = tiny(outputs=["runout", "profiles", "peaks"])
    body["scene"]["channel"] = {"length_m": 0.5, "width_m": 0.06, "height_m": 0.3, "reservoir_length_m": 0.08}
    body["scene"]["particles"]["count"] = 2100
    body["run"] = {**body["run"], "end_time_s": 0.1, "settling": {"min_time_s": 0.05, "max_time_s": 0.3}}
    request = SimulationRequest.model_validate(body)
    monkeypatch.setenv("RUNOUT_SETTLED_CACHE_DIR", "off")  # each run settles its own column
    monkeypatch.setenv(cores.THREADS_ENV, "1")
    one = run_request(request, tmp_path / "one", write_files=False)
    monkeypatch.setenv(cores.THREADS_ENV, "2")
    two = run_request(request, tmp_path / "two", write_files=False)
    assert one["column"]["particle_count"] == 2100 and one["numerics"]["kernel_variant"] == "SRT"
    if two["cost"]["threads"] < 2:
        pytest.skip("one core or one numba thread here")
    assert two["numerics"]["kernel_variant"] == "SRT+threaded"
    drop = ("threads",)
    a, b = without_timings(one, drop), without_timings(two, drop)
    a["numerics"].pop("kernel_variant"), b["numerics"].pop("kernel_variant")
    assert a == b
