"""The lifecycle of a job over real HTTP, on SQLite and PostgreSQL (issue 10 §4): DELETE
cancels an active job (202) and removes an ended one with all its files (204, then 404),
the same for studies with their simulations; a study's simulation is not deleted alone
(409); deletion frees the tenant's storage quota; another tenant's DELETE is a 404 that
removes nothing; the RUNOUT_RETENTION_DAYS pass removes only jobs that ended long enough
ago. No worker runs: the tests play it through the store, as the job driver would.
"""

from __future__ import annotations

import contextlib
import json
import time

import pytest
from service_support import (PG_URL, LiveServer, assert_problem, play_worker, postgres_answers, postgres_schema,
                             tiny_request)

from api_schemas import SimulationRequest
from service import artifacts, auth, cost, retention
from service.settings import Settings

DAY_S = 86400.0


@pytest.fixture(params=["sqlite", "postgres"])
def serve(request, tmp_path):
    """serve(**settings): a LiveServer on this parameter's job store."""

    @contextlib.contextmanager
    def start(**overrides):
        values = {"data_dir": tmp_path / ".runout", "max_active_jobs_per_tenant": 50, **overrides}
        if request.param == "sqlite":
            with LiveServer(Settings(**values)) as live:
                yield live
            return
        if not postgres_answers():
            pytest.skip(f"PostgreSQL does not answer at {PG_URL}")
        with postgres_schema() as schema, LiveServer(Settings(**values, store_url=PG_URL,
                                                                store_schema=schema)) as live:
            yield live

    return start


@pytest.fixture
def server(serve):
    with serve(retention_days=1.0) as live:
        yield live


def submit(client, body=None, path="/v1/simulations"):
    response = client.post(path, json=body or tiny_request())
    assert response.status_code == 202, response.text
    return response.json()


def study_body(seed=1):
    return {**tiny_request(seed=seed), "levels_dt_fraction_of_tc": [0.05, 0.02]}


def root_of(server):
    return server.app.state.settings.resolved_artifacts_dir


def files_of(server, job_id):
    """Names in the artifacts directory that belong to this job."""
    return sorted(p.name for p in root_of(server).iterdir() if p.name.startswith(job_id))


def leave_checkpoint(server, job_id):
    """What a job whose worker was lost leaves beside its results."""
    checkpoint = artifacts.checkpoint_path(root_of(server), job_id)
    checkpoint.write_bytes(b"state")
    checkpoint.with_name(checkpoint.name + ".frames.h5").write_bytes(b"frames")
    artifacts.attempt_dir(root_of(server), job_id, 7).mkdir()


def end_as_worker(server, job_id, state, now=None):
    """Claim a job and end it without files (failed, cancelled)."""
    store = server.app.state.store
    job = store.get_job(job_id)
    if job.state == "queued":
        job = store.claim(job_id, "test-worker", lease_s=60, max_attempts=3)
    error = {"type": "urn:runout:problem:simulation-failed", "title": "Simulation failed", "status": 422,
             "detail": "NaN"} if state == "failed" else None
    assert store.finish(job_id, job.lease_owner, job.attempt, state, error=error, now=now)


def play_study(server, study_id, now=None):
    """Every simulation of the study succeeds, then the study is assembled and published."""
    store = server.app.state.store
    for child in store.children(study_id):
        play_worker(server, child.id, now=now)
    job = store.claim(study_id, "test-worker", lease_s=60, max_attempts=3)
    out = artifacts.attempt_dir(root_of(server), study_id, job.attempt)
    out.mkdir(parents=True)
    (out / "study.json").write_text(json.dumps({"levels": []}))
    (out / "study.h5").write_bytes(b"h5")
    (out / "work_precision.png").write_bytes(b"png")
    artifacts.publish(root_of(server), study_id, job.attempt)
    assert store.finish(study_id, "test-worker", job.attempt, "succeeded", result={}, now=now)


# --- simulations -----------------------------------------------------------------------

def test_delete_cancels_an_active_job_and_removes_it_once_it_has_ended(server, a):
    queued = submit(a)
    url = f"/v1/simulations/{queued['id']}"
    response = a.delete(url)
    assert response.status_code == 202 and response.json()["state"] == "cancelled"
    assert response.json()["finished_at"] is not None
    assert a.get(url).json()["state"] == "cancelled"  # readable until deleted
    response = a.delete(url)
    assert response.status_code == 204 and response.content == b""
    assert_problem(a.get(url), 404)
    assert_problem(a.delete(url), 404)

    running = submit(a)
    url = f"/v1/simulations/{running['id']}"
    server.app.state.store.claim(running["id"], "w", 60, 3)
    response = a.delete(url)
    assert response.status_code == 202
    assert response.json()["state"] == "running" and response.json()["cancel_requested"]
    assert a.delete(url).status_code == 202  # still running: asked again, nothing removed
    assert a.get(url).json()["state"] == "running"
    end_as_worker(server, running["id"], "cancelled")  # the worker saw the flag
    assert a.delete(url).status_code == 204
    assert_problem(a.get(url), 404)


@pytest.mark.parametrize("state", ["succeeded", "failed"])
def test_deleting_an_ended_job_removes_its_record_and_every_file(server, a, state):
    job, neighbour = submit(a), submit(a, tiny_request(seed=2))
    play_worker(server, neighbour["id"])
    if state == "succeeded":
        play_worker(server, job["id"])
    else:
        end_as_worker(server, job["id"], "failed")
    leave_checkpoint(server, job["id"])
    assert len(files_of(server, job["id"])) == (4 if state == "succeeded" else 3)
    url = f"/v1/simulations/{job['id']}"
    assert a.get(url).json()["state"] == state
    assert a.delete(url).status_code == 204
    assert files_of(server, job["id"]) == []
    for suffix in ("", "/result", "/result.h5", "/plots/runout.png"):
        assert_problem(a.get(url + suffix), 404)
    assert [j["id"] for j in a.get("/v1/simulations").json()["items"]] == [neighbour["id"]]
    assert server.app.state.store.get_job(job["id"]) is None
    # the neighbour is untouched
    assert files_of(server, neighbour["id"]) == [neighbour["id"]]
    assert a.get(f"/v1/simulations/{neighbour['id']}/result").status_code == 200


def test_deleting_frees_the_tenants_storage_quota(serve):
    per_job = cost.estimate(SimulationRequest.model_validate(tiny_request()), Settings()).output_bytes
    with serve(max_stored_bytes_per_tenant=int(2.5 * per_job)) as server, \
            server.client(auth.issue_key(server.app.state.store, "team-a")) as a:
        first, second = submit(a), submit(a, tiny_request(seed=2))
        assert first["cost"]["output_bytes"] == per_job
        play_worker(server, first["id"])
        play_worker(server, second["id"])  # succeeded results hold their bytes
        problem = assert_problem(a.post("/v1/simulations", json=tiny_request(seed=3)), 422)
        assert problem["type"].endswith("storage-quota-exceeded")
        assert a.delete(f"/v1/simulations/{first['id']}").status_code == 204
        third = submit(a, tiny_request(seed=3))
        assert_problem(a.post("/v1/simulations", json=tiny_request(seed=4)), 422)
        assert a.delete(f"/v1/simulations/{third['id']}").status_code == 202  # cancelled: holds nothing
        submit(a, tiny_request(seed=4))


def test_another_tenants_delete_is_404_and_removes_nothing(server, a, b):
    done, queued = submit(a), submit(a, tiny_request(seed=2))
    play_worker(server, done["id"])
    study = submit(a, study_body(), "/v1/studies")
    play_study(server, study["id"])
    cancelled_study = submit(a, study_body(seed=2), "/v1/studies")
    assert a.delete(f"/v1/studies/{cancelled_study['id']}").status_code == 202
    before = {job_id: files_of(server, job_id) for job_id in (done["id"], study["id"])}
    targets = [f"/v1/simulations/{done['id']}", f"/v1/simulations/{queued['id']}",
               f"/v1/studies/{study['id']}", f"/v1/studies/{cancelled_study['id']}",
               *(f"/v1/simulations/{j['id']}" for j in study["jobs"])]
    for path in targets:
        problem = assert_problem(b.delete(path), 404)
        assert "team-a" not in json.dumps(problem)
        assert a.get(path).status_code == 200, path
    assert {job_id: files_of(server, job_id) for job_id in before} == before == {
        done["id"]: [done["id"]], study["id"]: [study["id"]]}
    assert all(files_of(server, j["id"]) == [j["id"]] for j in study["jobs"])
    assert a.get(f"/v1/simulations/{queued['id']}").json()["state"] == "queued"  # not cancelled either
    assert a.get(f"/v1/simulations/{done['id']}/result.h5").status_code == 200
    assert a.get(f"/v1/studies/{study['id']}/result").status_code == 200
    # the store refuses it too, whatever the caller
    assert server.app.state.store.delete_ended(done["id"], "team-b") == ()
    assert server.app.state.store.get_job(done["id"], "team-a").state == "succeeded"


# --- studies ---------------------------------------------------------------------------

def test_a_study_is_cancelled_while_any_of_it_runs_then_removed_with_its_simulations(server, a):
    study = submit(a, study_body(), "/v1/studies")
    url = f"/v1/studies/{study['id']}"
    first, second = (j["id"] for j in study["jobs"])
    store = server.app.state.store
    store.claim(first, "w", 60, 3)  # one level runs
    response = a.delete(url)
    assert response.status_code == 202
    assert {j["id"]: j["state"] for j in response.json()["jobs"]} == {first: "running", second: "cancelled"}
    assert store.get_job(study["id"]).state == "cancelled" and store.get_job(first).cancel_requested
    assert a.delete(url).status_code == 202  # the study row has ended, one of its simulations has not
    assert a.get(url).status_code == 200 and a.get(f"/v1/simulations/{first}").status_code == 200
    end_as_worker(server, first, "cancelled")
    leave_checkpoint(server, first)
    assert a.delete(url).status_code == 204
    for path in (url, f"/v1/simulations/{first}", f"/v1/simulations/{second}"):
        assert_problem(a.get(path), 404)
    assert files_of(server, first) == [] and store.children(study["id"]) == []


def test_a_study_and_its_simulations_are_deleted_together_never_one_simulation_alone(server, a):
    study = submit(a, study_body(), "/v1/studies")
    play_study(server, study["id"])
    children = [j["id"] for j in study["jobs"]]
    leave_checkpoint(server, children[0])
    response = a.delete(f"/v1/simulations/{children[0]}")
    problem = assert_problem(response, 409)
    assert problem["type"].endswith("part-of-study") and problem["study_id"] == study["id"]
    assert problem["study"] == f"/v1/studies/{study['id']}" and problem["state"] == "succeeded"
    assert a.get(f"/v1/simulations/{children[0]}/result").status_code == 200
    assert files_of(server, study["id"]) == [study["id"]]
    assert a.delete(f"/v1/studies/{study['id']}").status_code == 204
    for job_id in (study["id"], *children):
        assert files_of(server, job_id) == []
        assert server.app.state.store.get_job(job_id) is None
    assert_problem(a.get(f"/v1/studies/{study['id']}/result"), 404)
    assert_problem(a.get(f"/v1/simulations/{children[1]}"), 404)
    assert a.get("/v1/studies").json()["items"] == [] and a.get("/v1/simulations").json()["items"] == []


# --- retention -------------------------------------------------------------------------

def test_the_retention_pass_removes_only_jobs_that_ended_long_enough_ago(server, a, b):
    store, settings = server.app.state.store, server.app.state.settings
    now = time.time()
    old, young = now - 1.5 * DAY_S, now - 0.5 * DAY_S
    old_done, young_done, old_failed, running, queued = (submit(a, tiny_request(seed=s))["id"]
                                                         for s in range(1, 6))
    play_worker(server, old_done, now=old)
    play_worker(server, young_done, now=young)
    end_as_worker(server, old_failed, "failed", now=old)
    store.claim(running, "w", 60, 3, now=old)  # started long ago, still running
    other_tenant = submit(b)["id"]
    play_worker(server, other_tenant, now=old)
    study = submit(a, study_body(), "/v1/studies")
    busy_level, idle_level = (j["id"] for j in study["jobs"])
    store.claim(busy_level, "w", 60, 3, now=old)
    for job_id in (study["id"], idle_level, busy_level):
        store.request_cancel(job_id, "team-a", now=old)  # the study ended long ago, one level still runs

    off = settings.model_copy(update={"retention_days": None})
    assert retention.sweep(store, off, now=now) == ()
    assert a.get(f"/v1/simulations/{old_done}").status_code == 200

    removed = retention.sweep(store, settings, now=now)
    assert sorted(removed) == sorted([old_done, old_failed, other_tenant])
    for job_id in removed:
        assert_problem(a.get(f"/v1/simulations/{job_id}"), 404)
        assert files_of(server, job_id) == []
    assert a.get(f"/v1/simulations/{young_done}/result").status_code == 200
    assert a.get(f"/v1/simulations/{running}").json()["state"] == "running"
    assert a.get(f"/v1/simulations/{queued}").json()["state"] == "queued"
    assert a.get(f"/v1/studies/{study['id']}").status_code == 200

    end_as_worker(server, busy_level, "cancelled", now=old)  # its last level ends: now it goes, whole
    assert sorted(retention.sweep(store, settings, now=now)) == sorted([study["id"], busy_level, idle_level])
    assert_problem(a.get(f"/v1/studies/{study['id']}"), 404)
    assert retention.sweep(store, settings, now=now + DAY_S) == (young_done,)
