"""`/v1/sweeps` of a bench-test scene kind (issue 27) over HTTP: a heap sweep fans out into
ordinary kind simulations, the job driver runs them (the real engine, tiny heaps) and its
last one assembles sweep.json with the heap's observables, the chart and sweep.h5; a
parameter a kind has not is a 422 naming the field."""

from __future__ import annotations

import h5py
import pytest
from service_support import LiveServer, assert_problem, tiny_kind_request

from api_schemas.sweep import SweepResult
from service import auth
from service.settings import Settings

FRICTION = "scene.contact.tangential.friction"


@pytest.fixture
def live(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
            yield server, client


def heap_sweep(**extra) -> dict:
    return {"scene": tiny_kind_request("cylinder_lift", count=120),
            "parameters": [{"path": FRICTION, "values": [0.3, 0.6]}], "seeds": [1], **extra}


def test_a_heap_sweep_runs_its_points_as_kind_jobs_and_is_assembled(live, tmp_path):
    from worker.jobdriver import execute_job

    server, a = live
    response = a.post("/v1/sweeps", json=heap_sweep())
    assert response.status_code == 202, response.text
    sweep = response.json()
    assert [(j["point"], j["values"], j["seed"]) for j in sweep["jobs"]] == [
        (0, {FRICTION: 0.3}, 1), (1, {FRICTION: 0.6}, 1)]
    job = a.get(sweep["jobs"][1]["links"]["self"]).json()  # an ordinary simulation job
    assert job["state"] == "queued" and job["cost"]["particles"] == 120 and job["cost"]["point"]["index"] == 1
    store, root = server.app.state.store, server.app.state.settings.resolved_artifacts_dir
    request = store.get_job(job["id"]).request
    assert request["scene"]["kind"] == "cylinder_lift" and request["outputs"] == []
    assert request["scene"]["contact"]["tangential"]["friction"] == 0.6
    for child in sweep["jobs"]:  # the job driver, as a worker runs them; the last one assembles the sweep
        execute_job(store, child["id"], root, "test-worker")
    done = a.get(f"/v1/sweeps/{sweep['id']}").json()
    assert done["state"] == "succeeded", done["error"]
    result = a.get(done["links"]["result"]).json()
    SweepResult.model_validate(result)
    assert (result["scene_kind"], result["block"], result["headline"]) == ("cylinder_lift", "heap", "angle_of_repose_deg")
    for point, run in zip(result["points"], sweep["jobs"]):
        heap = a.get(f"/v1/simulations/{run['id']}/result").json()["heap"]
        assert point["observables"]["runout_radius_m"]["by_seed"] == [pytest.approx(heap["runout_radius_m"])]
        assert point["heap"]["aspect_ratio"] == pytest.approx(heap["aspect_ratio"]) and point["particle_count"] == 120
    if result["points"][0]["observables"]["angle_of_repose_deg"]["mean"] is not None:
        assert set(done["links"]["plots"]) == {"angle_of_repose_deg"}
        assert a.get(done["links"]["plots"]["angle_of_repose_deg"]).content[:8] == b"\x89PNG\r\n\x1a\n"
    assert_problem(a.get(f"/v1/sweeps/{sweep['id']}/plots/runout_m.png"), 404)  # no column charts
    (tmp_path / "sweep.h5").write_bytes(a.get(done["links"]["result_h5"]).content)
    with h5py.File(tmp_path / "sweep.h5") as f:
        assert f["points/runout_radius_m"].shape == (2,) and f["points/runout_radius_m_by_seed"].shape == (2, 1)


@pytest.mark.parametrize("kind, parameter, field, words", [
    ("hopper_discharge", {"path": "aspect_ratio", "values": [1.0, 2.0]}, "parameters[0].path",
     "means nothing for scene.kind = 'hopper_discharge'"),
    ("rotating_drum", {"path": "scene.channel.width_m", "values": [0.1]}, "parameters[0].path",
     "'scene.channel.width_m': 'scene.channel' is not a field of the request"),
    ("hopper_discharge", {"path": "scene.hopper.outlet_diameter_m", "values": [0.03, 0.07]}, "parameters[0].values[1]",
     "must be below scene.hopper.diameter_m"),
])
def test_a_parameter_the_kind_has_not_is_a_422_naming_the_field(live, kind, parameter, field, words):
    _, a = live
    body = {"scene": tiny_kind_request(kind), "parameters": [parameter], "seeds": [1]}
    problem = assert_problem(a.post("/v1/sweeps", json=body), 422)
    errors = {e["field"]: e for e in problem["errors"]}
    assert field in errors and words in errors[field]["message"], problem
    assert a.get("/v1/sweeps").json()["items"] == []
