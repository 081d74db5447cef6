"""The HTTP API over real HTTP (uvicorn on a free port): every endpoint and error path.

No worker runs here: jobs stay queued unless a test plays the worker through the store
(claim, write files, publish), which is what the driver does in the end-to-end tests.
"""

from __future__ import annotations

import copy
import json

import h5py
import pytest
from service_support import PNG, LiveServer, assert_problem, play_worker, tiny_request

from api_schemas import SimulationRequest, preset_names
from service import auth
from service.settings import Settings



@pytest.fixture
def server(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout", max_active_jobs_per_tenant=50)) as live:
        yield live


@pytest.fixture
def keys(server):
    store = server.app.state.store
    return {tenant: auth.issue_key(store, tenant) for tenant in ("team-a", "team-b")}


@pytest.fixture
def a(server, keys):
    with server.client(keys["team-a"]) as client:
        yield client


@pytest.fixture
def b(server, keys):
    with server.client(keys["team-b"]) as client:
        yield client


def submit(client, body=None, **headers):
    response = client.post("/v1/simulations", json=body or tiny_request(), headers=headers)
    assert response.status_code == 202, response.text
    return response.json()


# --- health, schema --------------------------------------------------------------------

def test_health_readiness_and_openapi(server):
    with server.client() as anonymous:
        assert anonymous.get("/healthz").json() == {"status": "ok"}
        ready = anonymous.get("/readyz").json()
        assert ready["status"] == "ready" and ready["checks"]["store"] == "ok"
        schema = anonymous.get("/openapi.json").json()
    for path in ("/v1/simulations", "/v1/simulations/{job_id}", "/v1/simulations/{job_id}/result",
                 "/v1/simulations/{job_id}/result.h5", "/v1/simulations/{job_id}/plots/{name}.png",
                 "/v1/presets", "/v1/presets/{name}", "/healthz", "/readyz"):
        assert path in schema["paths"], path
    assert "delete" in schema["paths"]["/v1/simulations/{job_id}"]
    request_schema = schema["components"]["schemas"]["SimulationRequest"]
    assert len(request_schema["examples"]) == len(preset_names())


def test_readiness_fails_with_503_when_the_store_does_not_answer(server, monkeypatch):
    def down():
        raise ConnectionError("store down")

    monkeypatch.setattr(server.app.state.store, "ping", down)
    with server.client() as anonymous:
        body = assert_problem(anonymous.get("/readyz"), 503)
    assert body["checks"]["store"].startswith("unavailable")


# --- authentication --------------------------------------------------------------------

@pytest.mark.parametrize("header", [None, "Bearer nope", "Basic dXNlcjpwYXNz", "Bearer rk_000000000000_" + "x" * 43])
def test_requests_without_a_valid_key_are_401(server, keys, header):
    headers = {"Authorization": header} if header else {}
    with server.client() as client:
        for method, path in (("GET", "/v1/simulations"), ("POST", "/v1/simulations"), ("GET", "/v1/presets")):
            response = client.request(method, path, headers=headers, json=tiny_request())
            assert_problem(response, 401)
            assert response.headers["www-authenticate"].startswith("Bearer")


def test_a_revoked_key_stops_working(server, keys, a):
    assert a.get("/v1/simulations").status_code == 200
    assert auth.revoke(server.app.state.store, keys["team-a"])
    assert_problem(a.get("/v1/simulations"), 401)


def test_anonymous_access_only_when_configured(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / "d", allow_anonymous=True)) as live, live.client() as anon:
        job = submit(anon)
        assert anon.get(f"/v1/simulations/{job['id']}").json()["state"] == "queued"


# --- submit ----------------------------------------------------------------------------

def test_submit_answers_202_with_location_and_the_job_resource(a):
    response = a.post("/v1/simulations", json=tiny_request())
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/v1/simulations/{job['id']}"
    assert job["state"] == "queued" and job["attempt"] == 0 and job["error"] is None
    assert job["progress"]["fraction"] == 0.0 and job["progress"]["eta_s"] is None
    assert job["progress"]["simulated_time_s"] is None and job["created_at"].endswith("Z")
    assert job["started_at"] is None and job["finished_at"] is None and job["warnings"] == []
    assert job["cost"]["particles"] == 30 and job["links"]["self"] == response.headers["location"]
    assert a.get(response.headers["location"]).json()["id"] == job["id"]


def test_validation_errors_name_the_field_and_its_allowed_range(a):
    body = tiny_request()
    body["scene"]["particles"]["psd"]["radius_m"] = -0.01
    body["run"]["surprise"] = 1
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    by_field = {e["field"]: e for e in problem["errors"]}
    radius = by_field["scene.particles.psd.radius_m"]
    assert radius["allowed"] == "[1e-05, 0.5]" and "[1e-05, 0.5]" in radius["message"]
    assert by_field["run.surprise"]["type"] == "extra_forbidden"


def test_table_psd_errors_point_at_the_entry(a):
    body = tiny_request()
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": [0.004, 0.003],
                                         "cumulative_fraction": [0.0, 1.0], "basis": "number"}
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert "scene.particles.psd.radius_m[1]" in [e["field"] for e in problem["errors"]]


@pytest.mark.parametrize("content", [b"", b"[1, 2]"])  # not JSON at all: 400, test_service_strict_input.py
def test_malformed_bodies_are_422_problems(a, content):
    response = a.post("/v1/simulations", content=content, headers={"content-type": "application/json"})
    assert assert_problem(response, 422)["errors"]


def test_unstable_time_step_is_refused_with_the_largest_allowed_dt(a):
    body = tiny_request()
    body["run"]["dt_s"] = 0.01
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    error = problem["errors"][0]
    assert error["field"] == "run.dt_s" and 0 < error["max_dt_s"] < 0.01


def test_an_over_damped_contact_is_refused_as_a_damping_problem_naming_the_damping(a):
    """Issue 31: a dashpot 10.8x critical limits the time step, but the fix is the damping:
    the 422 names scene.contact.normal.damping_n_s_m and says over-damped, not only dt."""
    body = tiny_request()
    body["scene"]["contact"]["normal"] = {"stiffness_n_m": 2e3, "damping_n_s_m": 20.0}
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    (error,) = problem["errors"]
    assert problem["title"] == "Contact over-damped"
    assert error["field"] == "scene.contact.normal.damping_n_s_m"
    assert "over-damped" in error["message"] and "critical damping" in error["message"]
    body["scene"]["contact"]["tangential"]["damping_n_s_m"] = 20.0  # the normal one is still the worst
    body["scene"]["contact"]["normal"]["damping_n_s_m"] = 0.2
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert problem["errors"][0]["field"] == "scene.contact.tangential.damping_n_s_m", problem


def test_a_job_over_the_limits_is_refused_with_its_estimate(tmp_path):
    settings = Settings(data_dir=tmp_path / "d", allow_anonymous=True, max_particles=10, max_end_time_s=1.0)
    with LiveServer(settings) as live, live.client() as anon:
        body = tiny_request(end_time_s=2.0)
        problem = assert_problem(anon.post("/v1/simulations", json=body), 422)
    assert problem["estimate"]["particles"] == 30
    fields = {e["field"] for e in problem["errors"]}
    assert fields == {"scene.particles.count", "run.end_time_s"}  # refused before it was stored:
    assert live.app.state.store.list_jobs("anonymous") == []


def test_body_size_limit_is_413_with_or_without_content_length(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / "d", allow_anonymous=True, max_body_bytes=4096)) as live, \
            live.client() as anon:
        big = tiny_request()
        big["padding"] = "x" * 5000
        assert_problem(anon.post("/v1/simulations", json=big), 413)
        chunks = (b"x" * 1024 for _ in range(8))
        assert_problem(anon.post("/v1/simulations", content=chunks), 413)
        assert anon.post("/v1/simulations", json=tiny_request()).status_code == 202


def test_per_tenant_active_jobs_limit_is_429_with_retry_after(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / "d", max_active_jobs_per_tenant=2, retry_after_s=7)) as live:
        key_a = auth.issue_key(live.app.state.store, "team-a")
        key_b = auth.issue_key(live.app.state.store, "team-b")
        with live.client(key_a) as a, live.client(key_b) as b:
            first = submit(a)
            submit(a)
            response = a.post("/v1/simulations", json=tiny_request())
            assert_problem(response, 429)
            assert response.headers["retry-after"] == "7"
            submit(b)  # the limit is per tenant
            assert a.delete(f"/v1/simulations/{first['id']}").status_code == 202
            submit(a)  # a cancelled job frees its slot


def test_idempotency_key_returns_the_first_job(a):
    first = submit(a, **{"Idempotency-Key": "order-42"})
    replay = a.post("/v1/simulations", json=tiny_request(), headers={"Idempotency-Key": "order-42"})
    assert replay.status_code == 202 and replay.json()["id"] == first["id"]
    assert replay.headers["idempotent-replayed"] == "true"
    assert len(a.get("/v1/simulations").json()["items"]) == 1
    other = tiny_request(seed=2)
    problem = assert_problem(a.post("/v1/simulations", json=other, headers={"Idempotency-Key": "order-42"}), 422)
    assert problem["job_id"] == first["id"]


# --- read ------------------------------------------------------------------------------

def test_list_is_newest_first_paginated_and_filtered(a, b):
    ids = [submit(a, tiny_request(seed=s))["id"] for s in range(1, 4)]
    submit(b)
    page = a.get("/v1/simulations", params={"limit": 2}).json()
    assert [j["id"] for j in page["items"]] == [ids[2], ids[1]]
    rest = a.get("/v1/simulations", params={"limit": 2, "cursor": page["next_cursor"]}).json()
    assert [j["id"] for j in rest["items"]] == [ids[0]] and rest["next_cursor"] is None
    assert a.get(page["links"]["next"]).json() == rest
    a.delete(f"/v1/simulations/{ids[1]}")
    cancelled = a.get("/v1/simulations", params={"state": "cancelled"}).json()["items"]
    assert [j["id"] for j in cancelled] == [ids[1]]
    assert_problem(a.get("/v1/simulations", params={"state": "lost"}), 422)
    assert_problem(a.get("/v1/simulations", params={"cursor": "garbage!"}), 422)
    assert_problem(a.get("/v1/simulations", params={"limit": 0}), 422)


def test_result_before_it_exists_is_409_with_the_state(a):
    job = submit(a)
    for suffix in ("/result", "/result.h5", "/plots/runout.png"):
        problem = assert_problem(a.get(f"/v1/simulations/{job['id']}{suffix}"), 409)
        assert problem["state"] == "queued"


def test_downloads_of_a_succeeded_job(server, a, tmp_path):
    job = submit(a)
    play_worker(server, job["id"])
    resource = a.get(f"/v1/simulations/{job['id']}").json()
    assert resource["state"] == "succeeded" and resource["progress"]["fraction"] == 1.0
    assert resource["links"]["plots"] == {"runout": f"/v1/simulations/{job['id']}/plots/runout.png"}
    assert resource["summary"] == {"runout": {"final_m": 0.123}}
    assert a.get(resource["links"]["result"]).json() == {"runout": {"final_m": 0.123}}
    h5 = a.get(resource["links"]["result_h5"])
    assert h5.status_code == 200
    assert f'filename="runout-{job["id"]}.h5"' in h5.headers["content-disposition"]
    (tmp_path / "x.h5").write_bytes(h5.content)
    with h5py.File(tmp_path / "x.h5") as f:
        assert list(f["observables/runout/value"][:]) == [0.1, 0.123]
    png = a.get(resource["links"]["plots"]["runout"])
    assert png.headers["content-type"] == "image/png" and png.content == PNG
    assert_problem(a.get(f"/v1/simulations/{job['id']}/plots/missing.png"), 404)
    for bad in ("..%2F..%2Fresult", "UPPER", "a.b", "%2e%2e"):
        assert a.get(f"/v1/simulations/{job['id']}/plots/{bad}.png").status_code == 404


def test_unknown_and_malformed_ids_are_404(a):
    for job_id in ("6f9619ff-8b86-4d11-b42d-00c04fc964ff", "not-a-uuid", "..", "%2e%2e%2fetc"):
        for method, suffix in (("GET", ""), ("GET", "/result"), ("GET", "/result.h5"),
                               ("GET", "/plots/runout.png"), ("DELETE", "")):
            response = a.request(method, f"/v1/simulations/{job_id}{suffix}")
            assert response.status_code == 404, (job_id, suffix)


def test_another_tenants_job_is_404_on_every_endpoint(server, a, b):
    job = submit(a)
    play_worker(server, job["id"])
    for method, suffix in (("GET", ""), ("GET", "/result"), ("GET", "/result.h5"),
                           ("GET", "/plots/runout.png"), ("DELETE", "")):
        problem = assert_problem(b.request(method, f"/v1/simulations/{job['id']}{suffix}"), 404)
        assert "team-a" not in json.dumps(problem)
    assert b.get("/v1/simulations").json()["items"] == []
    assert a.get(f"/v1/simulations/{job['id']}/result").status_code == 200  # b's DELETE removed nothing
    assert (server.app.state.settings.resolved_artifacts_dir / job["id"] / "result.h5").is_file()


# --- cancel and delete (the whole lifecycle, on both stores: test_service_lifecycle.py) --

def test_cancel_queued_running_and_delete_finished(server, a):
    queued = submit(a)
    response = a.delete(f"/v1/simulations/{queued['id']}")
    assert response.status_code == 202 and response.json()["state"] == "cancelled"
    assert response.json()["finished_at"] is not None
    running = submit(a)
    server.app.state.store.claim(running["id"], "w", 60, 3)
    response = a.delete(f"/v1/simulations/{running['id']}")
    assert response.status_code == 202
    assert response.json()["state"] == "running" and response.json()["cancel_requested"]
    done = submit(a)
    play_worker(server, done["id"])
    assert a.delete(f"/v1/simulations/{done['id']}").status_code == 204
    assert_problem(a.get(f"/v1/simulations/{done['id']}"), 404)


# --- presets ---------------------------------------------------------------------------

def test_presets_are_request_bodies_that_can_be_posted_unchanged(a):
    items = a.get("/v1/presets").json()["items"]
    assert [p["name"] for p in items] == preset_names()
    body = a.get(items[0]["links"]["self"]).json()
    assert SimulationRequest.model_validate(body).as_json() == body
    assert a.post("/v1/simulations", json=body).status_code == 202
    assert_problem(a.get("/v1/presets/no-such-scene"), 404)


# --- server errors ---------------------------------------------------------------------

def test_unexpected_errors_still_answer_problem_json(server, a, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(server.app.state.store, "list_jobs", broken)
    body = assert_problem(a.get("/v1/simulations"), 500)
    assert "boom" not in body["detail"]


def test_unknown_routes_and_methods_are_problems(a):
    assert_problem(a.get("/v2/nothing"), 404)
    assert_problem(a.put("/v1/simulations"), 405)


def test_submitted_request_is_stored_as_validated_json(server, a):
    body = copy.deepcopy(tiny_request())
    job = submit(a, body)
    stored = server.app.state.store.get_job(job["id"])
    assert SimulationRequest.model_validate(stored.request) == SimulationRequest.model_validate(body)
    assert stored.sent_at is not None  # handed to the workers, so no reconciler sends it again


def test_broker_down_fails_the_job_with_503_instead_of_leaving_it_queued(tmp_path):
    from service_support import free_port

    settings = Settings(data_dir=tmp_path / "d", allow_anonymous=True,
                        broker_url=f"redis://127.0.0.1:{free_port()}/0")  # nothing listens there
    with LiveServer(settings) as live, live.client() as anon:
        response = anon.post("/v1/simulations", json=tiny_request())
        assert assert_problem(response, 503)["type"].endswith("broker-unavailable")
        assert response.headers["retry-after"]
        [job] = live.app.state.store.list_jobs("anonymous")
        assert job.state == "failed" and job.error["title"] == "Broker unavailable" and job.sent_at is None
        ready = assert_problem(anon.get("/readyz"), 503)
        assert ready["checks"]["broker"].startswith("unavailable") and ready["checks"]["store"] == "ok"
