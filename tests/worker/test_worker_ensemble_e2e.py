"""An ensemble simulation as a family of jobs across the workers (issue 9), end to end:
`runout serve` with two worker processes, the real pipeline, real HTTP."""

from __future__ import annotations

import pytest
from service_support import ServiceProcesses, tiny_request, wait_until, watch

from api_schemas import SimulationRequest
from runout.pipeline import run_request
from service import artifacts
from tests.runout.scenes import without_timings

pytestmark = pytest.mark.slow



def ensemble(end_time_s=0.3, seeds=(2, 3), stop_at_rest=True):
    """`stop_at_rest=False` for a family that must still be running when the test acts on it:
    the tiny deposit comes to rest within a few seconds, and a run that has ended can no
    longer be cancelled."""
    body = tiny_request(end_time_s=end_time_s)
    body["run"].update(seeds=list(seeds), companion_run=True, stop_at_rest=stop_at_rest)
    return body


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    processes = ServiceProcesses(tmp_path_factory.mktemp("ensemble") / ".runout",
                                 {"RUNOUT_WORKER_CONCURRENCY": "2"}).start()
    yield processes
    processes.stop()


def test_the_runs_spread_over_the_workers_and_gather_into_the_sequential_result(service, tmp_path):
    body = ensemble()
    with service.client() as client:
        job = client.submit(body)
        assert [r["kind"] for r in job["runs"]] == ["main", "companion", "ensemble", "ensemble"]
        listed = client.list_simulations(limit=100)["items"]
        assert [j["id"] for j in listed] == [job["id"]]  # the runs are listed by their simulation
        final = watch(client, job["id"])[-1]
        assert final["state"] == "succeeded", final
        assert all(r["state"] == "succeeded" for r in final["runs"])
        summary = client.result(job["id"])
    local = run_request(SimulationRequest.model_validate(body), tmp_path)
    assert without_timings(summary) == without_timings(local)
    # two workers: at most two at once (fewer when one worker took runs while the other warmed up)
    assert summary["cost"]["runs"] == 4 and 1 <= summary["cost"]["parallel_runs"] <= 2
    store = service.store()
    try:
        children = store.children(job["id"])
    finally:
        store.close()
    root = service.data_dir / "artifacts"
    assert not any(any(root.glob(f"{c.id}.outcome*")) for c in children)  # of every attempt
    assert not any(root.glob(f"{job['id']}.frames*"))
    assert (artifacts.job_dir(root, job["id"]) / "result.h5").is_file()


def test_a_failed_run_fails_its_simulation_naming_the_run(service):
    with service.client() as client:
        job = client.submit(ensemble(end_time_s=20.0, seeds=(2,), stop_at_rest=False))
        companion = next(r for r in job["runs"] if r["kind"] == "companion")
        wait_until(lambda: client.get(job["id"])["state"] == "running", 120, 0.1, what="ensemble running")
        client.cancel(companion["id"])  # one run alone: it ends cancelled, the others go on
        final = watch(client, job["id"], timeout_s=180)[-1]
    assert final["state"] == "failed", final
    assert final["error"]["type"].endswith("ensemble-run-failed")
    assert "companion run" in final["error"]["detail"] and companion["id"] in final["error"]["detail"]
    assert [r["id"] for r in final["error"]["runs"]] == [companion["id"]]


def test_cancelling_the_simulation_cancels_every_run(service):
    with service.client() as client:
        job = client.submit(ensemble(end_time_s=30.0, stop_at_rest=False))
        wait_until(lambda: client.get(job["id"])["progress"]["fraction"] > 0, 120, 0.1, what="ensemble running")
        client.cancel(job["id"])
        final = watch(client, job["id"], timeout_s=60)[-1]
        assert final["state"] == "cancelled"
        wait_until(lambda: all(r["state"] == "cancelled" for r in client.get(job["id"])["runs"]), 60, 0.2,
                   what="every run cancelled")


def test_a_worker_killed_in_a_run_of_the_family_is_replaced_and_the_family_gathers_once(service, tmp_path):
    """SIGKILL the worker holding the main run once it has checkpointed: the run resumes on
    attempt 2, the family still gathers into the sequential result."""
    import os
    import signal

    from service_support import lease_pid, medium_request

    # Seeds no other test of the module settles (a settled column from the cache would leave
    # only the collapse, over before its first checkpoint on a fast host), and a collapse long
    # enough to checkpoint at RUNOUT_CHECKPOINT_INTERVAL_S (0.3 s) whatever the host's speed.
    body = medium_request(end_time_s=3.0, seed=31)
    body["run"]["seeds"] = [32]
    store = service.store()
    try:
        with service.client() as client:
            job = client.submit(body)
            main_run = job["runs"][0]["id"]
            checkpoint = service.data_dir / "artifacts" / f"{main_run}.checkpoint-1"  # attempt 1's

            def checkpointed():
                row = store.get_job(main_run)
                return row if row.state == "running" and checkpoint.exists() else None

            row = wait_until(checkpointed, 180, 0.05, what="main run checkpointed")
            os.kill(lease_pid(row.lease_owner), signal.SIGKILL)
            final = watch(client, job["id"], timeout_s=240)[-1]
            assert final["state"] == "succeeded", service.log_tail()
            summary = client.result(job["id"])
        assert store.get_job(main_run).attempt == 2
    finally:
        store.close()
    local = run_request(SimulationRequest.model_validate(body), tmp_path)
    assert without_timings(summary) == without_timings(local)
