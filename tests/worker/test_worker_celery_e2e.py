"""End to end with the scale-out setup: the API (`runout serve --no-worker`) dispatching to
a real Celery worker process (`runout worker`, prefork pool) over the real Redis at
127.0.0.1:6379 on a queue of its own, with the job store in PostgreSQL (a fresh schema;
SQLite when PostgreSQL does not answer): a simulation watched and downloaded, a cancel, a
pool process killed mid-run, a calibration whose second round the worker sends itself, and
a job stored but never sent."""

from __future__ import annotations

import uuid

import h5py
import pytest
from service_support import (kill_mid_run_and_watch, PG_URL, REDIS_URL, ServiceProcesses, assert_watched_a_rising_run,
                             medium_request, postgres_answers, postgres_schema, redis_answers, tiny_equipment_request, tiny_kind_request,
                             tiny_request, wait_until, watch)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    if not redis_answers():
        pytest.skip(f"Redis does not answer at {REDIS_URL}")
    env = {"RUNOUT_BROKER_URL": REDIS_URL, "RUNOUT_QUEUE_NAME": f"runout-test-{uuid.uuid4().hex[:10]}",
           "RUNOUT_RESEND_UNSENT_AFTER_S": "2"}
    data_dir = tmp_path_factory.mktemp("celery") / ".runout"
    if postgres_answers():
        with postgres_schema() as schema:
            env.update(RUNOUT_STORE_URL=PG_URL, RUNOUT_STORE_SCHEMA=schema)
            processes = ServiceProcesses(data_dir, env, serve_args=["--no-worker"], worker=True).start()
            yield processes
            processes.stop()
    else:
        processes = ServiceProcesses(data_dir, env, serve_args=["--no-worker"], worker=True).start()
        yield processes
        processes.stop()


def test_readiness_checks_the_broker(service):
    import httpx

    ready = httpx.get(f"{service.url}/readyz").json()
    assert ready["checks"] == {"store": "ok", "broker": "ok", "disk": "ok", "queue": "celery"}


def test_submit_watch_and_download_through_celery(service, tmp_path):
    with service.client() as client:
        job = client.submit(medium_request(end_time_s=1.0))
        seen = watch(client, job["id"], timeout_s=180)
        assert seen[-1]["state"] == "succeeded", service.log_tail()
        assert_watched_a_rising_run(seen)
        assert client.result(job["id"])["column"]["particle_count"] == 100
        with h5py.File(client.download_h5(job["id"], tmp_path / "run.h5")) as f:
            assert "h5md" in f
        name = next(iter(seen[-1]["links"]["plots"]))
        assert client.download_plot(job["id"], name, tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("kind, block", [("hopper_discharge", "discharge"), ("cylinder_lift", "heap"),
                                         ("rotating_drum", "drum")])
def test_a_bench_test_scene_runs_through_celery(service, tmp_path, kind, block):
    """issue 27: each scene kind end to end, its own block in result.json and its walls in
    result.h5."""
    with service.client() as client:
        job = client.submit(tiny_kind_request(kind))
        seen = watch(client, job["id"], timeout_s=300)
        assert seen[-1]["state"] == "succeeded", service.log_tail()
        result = client.result(job["id"])
        assert result["scene_kind"] == kind and result["particles_lost"] == 0
        assert "column" not in result and result[block] is not None
        if kind == "hopper_discharge":
            assert result["discharge"]["mass_flow_kg_s"] > 0.0 and result["particles_discharged"] > 0
        elif kind == "cylinder_lift":
            assert result["heap"]["runout_radius_m"] > result["heap"]["cylinder_radius_m"] * 0.9
        else:
            assert result["drum"]["dynamic_angle_deg"] > 0.0 and result["drum"]["torque_n_m"] > 0.0
        assert seen[-1]["summary"]["scene_kind"] == kind
        with h5py.File(client.download_h5(job["id"], tmp_path / "run.h5")) as f:
            assert f["particles/all/position/value"].shape == (1, 200, 3)
            assert "walls" in f and set(f["walls"]) <= {"silo", "bottom", "tube", "shell", "front", "back"}


def test_the_designers_equipment_with_a_stored_geometry_runs_through_celery(service, tmp_path):
    """issue 27: an equipment scene whose tray is a stored STL: the worker reads it from the
    store, counts the outlet's flow and the walls' loads, and keeps the region fields."""
    from runout.geometries import stl_bytes

    with service.client() as client:
        geometry = client.create_geometry("chute", "m", stl=stl_bytes("silo-chute/chute"))
        body = tiny_equipment_request(end_time_s=0.4)
        body["scene"]["walls"][3] = {"name": "chute", "geometry": {"type": "stored", "ref": geometry["id"]},
                                     "offset_m": [0.0, 0.0, 0.08]}  # its floor 0.11 m below the outlet
        job = client.submit(body)
        seen = watch(client, job["id"], timeout_s=300)
        assert seen[-1]["state"] == "succeeded", service.log_tail()
        result = client.result(job["id"])
        with h5py.File(client.download_h5(job["id"], tmp_path / "run.h5")) as f:
            assert f["fields/regions/bin/solid_fraction"].shape == (2, 2, 4) and "chute" in f["walls"]
    block = result["equipment"]
    assert result["scene_kind"] == "equipment" and result["particles_lost"] == 0
    assert block["planes"][0]["net_mass_kg"] > 0.0
    chute = next(w for w in block["walls"] if w["name"] == "chute")
    assert chute["triangles"] == 8 and chute["mean_force_n"] > 0.0
    assert result["request"]["scene"]["walls"][3]["geometry"]["record"]["sha256"] == geometry["sha256"]


def test_a_calibration_runs_its_rounds_through_celery(service):
    """Round 0 goes to the broker at submission; the worker that assembles it adds the
    confirmation round and sends that over the broker too (the job driver's dispatch hook
    as Celery wires it; no embedded runner here to pick the jobs up otherwise)."""
    from test_service_calibrations import calibration_body

    body = calibration_body(max_runs=10, budget={"max_runs": 10, "confirmation_runs": 2})
    body["scene"] = tiny_request(end_time_s=0.08)
    body["measurements"][0]["value"] = 0.08
    with service.client() as client:
        calibration = client.submit_calibration(body)
        assert [j["round"] for j in calibration["jobs"]] == [0] * 8
        done = client.wait_calibration(calibration["id"], timeout_s=300)
        assert done["state"] == "succeeded", (done["error"], service.log_tail())
        assert [j["round"] for j in done["jobs"]] == [0] * 8 + [1] * 2
        assert {j["state"] for j in done["jobs"]} == {"succeeded"}
        result = client.calibration_result(calibration["id"])
        assert [r["role"] for r in result["runs"]] == ["design"] * 8 + ["confirmation"] * 2
        assert all(r["observables"]["runout_m"] > 0 for r in result["runs"])
        assert client.delete_calibration(calibration["id"]) is None


def test_a_job_stored_but_never_sent_is_sent_by_the_reconciler_and_runs_once(service):
    """The API (or a worker adding a calibration's round) stopped between storing a job and
    sending its message: the job is queued and no message names it. The worker's reconciler
    sends it RUNOUT_RESEND_UNSENT_AFTER_S (2 s here) after it was stored."""
    from api_schemas import SimulationRequest
    from service.auth import hash_key
    from service.settings import Settings
    from service.simulations import cost_or_422

    request = SimulationRequest.model_validate(tiny_request())
    store = service.store()
    try:
        tenant = store.tenant_for_key_hash(hash_key(service.key))
        job, _ = store.create_job(tenant, request.as_json(), cost=cost_or_422(request, Settings()).as_dict())
        with service.client() as client:
            assert client.get(job.id)["state"] == "queued"
            assert watch(client, job.id, timeout_s=120)[-1]["state"] == "succeeded", service.log_tail()
        ran = store.get_job(job.id)
        assert ran.attempt == 1 and ran.sent_at is not None and ran.sent_at >= job.created_at + 2.0
        assert f"job {job.id} was stored but never sent" in service.log.read_text()
    finally:
        store.close()


def test_cancel_a_running_celery_job(service):
    with service.client() as client:
        job = client.submit(medium_request(end_time_s=30.0))
        wait_until(lambda: client.get(job["id"])["progress"]["fraction"] > 0, 180, 0.1, what="job running")
        client.cancel(job["id"])
        assert watch(client, job["id"], timeout_s=30)[-1]["state"] == "cancelled"


def test_a_pool_process_killed_mid_run_is_redelivered_and_finishes_once(service):
    kill_mid_run_and_watch(service, seed=5, running_timeout_s=180)


def test_a_material_card_by_reference_runs_through_celery_and_outlives_its_card(service):
    """Issue 26: a Hertz-Mindlin card (E, nu, e, mu_s, type-A rolling) named by a simulation's
    scene.material.ref; the Celery worker runs the resolved request, and result.json keeps
    the card's content after the card is deleted."""
    card = {"name": "glass beads, reduced modulus", "density_kg_m3": 2500,
            "contact": {"model": "hertz_mindlin",
                        "hertz_mindlin": {"young_modulus_pa": 1e6, "poisson_ratio": 0.25, "restitution": 0.7,
                                          "sliding_friction": 0.4, "rolling_friction": 0.1}},
            "provenance": {"source": "manual"}}
    body = tiny_request(end_time_s=0.08)
    del body["scene"]["contact"]
    with service.client() as client:
        stored = client.create_material(card)
        body["scene"]["material"] = {"ref": stored["id"]}
        job = client.submit(body)
        seen = watch(client, job["id"], timeout_s=180)
        assert seen[-1]["state"] == "succeeded", service.log_tail()
        client.delete_material(stored["id"])
        result = client.result(job["id"])
    material = result["request"]["scene"]["material"]
    assert material["density_kg_m3"] == 2500 and material["card"]["id"] == stored["id"]
    assert material["card"]["content"] == stored["content"]
    assert result["numerics"]["kernel_variant"] == "hertz_mindlin_SA-"
    assert result["contact"]["derived"]["particle_particle"]["rolling"] == {"model": "constant_torque",
                                                                           "friction": 0.1}
