"""Admission by output size and memory, the tenant storage quota, and step counts that
cannot be counted (issue 10), over real HTTP. No worker runs: jobs stay queued."""

from __future__ import annotations

import pytest
from service_support import LiveServer, assert_problem, tiny_request

from api_schemas import get_preset
from service import auth
from service.settings import Settings


@pytest.fixture
def client(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout", max_active_jobs_per_tenant=50,
                        max_stored_bytes_per_tenant=30 * 2**20)
    with LiveServer(settings) as live:
        with live.client(auth.issue_key(live.app.state.store, "team-a")) as a:
            yield a, live, settings


def preset(**run):
    body = get_preset("paper-mono-a1.1").as_json()
    body["run"]["end_time_s"] = 0.2
    body["run"].update(run)
    return body


def test_a_grid_that_would_exhaust_the_worker_is_refused_with_the_estimate_and_limit(client):
    a, _, settings = client
    body = preset()
    body["observables"] = {"fields": {"spacing_m": 1e-5}}
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert problem["type"].endswith("limits-exceeded")
    by_type = {e["message"].split(" ")[0]: e for e in problem["errors"]}
    stored, memory = by_type["bytes"], by_type["worker"]
    assert stored["field"] == memory["field"] == "observables.fields.spacing_m"
    assert stored["limit"] == settings.max_output_bytes and stored["value"] > 1e12
    assert memory["limit"] == settings.max_worker_memory_bytes and memory["value"] > 1e11
    assert problem["estimate"]["output_bytes"] == stored["value"]


def test_accepted_jobs_carry_the_byte_and_memory_estimate(client):
    a, _, _ = client
    job = a.post("/v1/simulations", json=tiny_request())
    assert job.status_code == 202, job.text
    cost = job.json()["cost"]
    assert cost["output_bytes"] > 0 and cost["worker_memory_bytes"] > cost["output_bytes"] / 100
    # the worst case behind the time limits counts at least the expected steps (counts, not times)
    assert cost["particle_steps"] >= cost["particle_steps_expected"] > 0
    assert {"estimated_wall_time_s", "upper_bound_wall_time_s", "soft_time_limit_s"} <= cost.keys()


def test_one_output_per_step_with_trajectories_is_refused(client):
    a, _, _ = client
    body = preset(end_time_s=2.5, output_interval_s=1e-9, trajectory_interval_s=1e-9)
    body["outputs"] = ["runout", "particles"]
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["run.trajectory_interval_s"]


def test_the_tenant_storage_quota_counts_queued_jobs(client):
    a, live, settings = client
    body = preset()
    body["outputs"] = ["runout", "fields"]  # about 3 MB estimated each at 0.2 s
    accepted = 0
    while True:
        response = a.post("/v1/simulations", json={**body, "run": {**body["run"], "seed": accepted + 1}})
        if response.status_code != 202:
            break
        accepted += 1
        assert accepted < 40, "the quota never applied"
    problem = assert_problem(response, 422)
    assert problem["type"].endswith("storage-quota-exceeded")
    assert problem["errors"][0]["limit"] == settings.max_stored_bytes_per_tenant
    assert accepted >= 2
    # another tenant has its own quota
    with live.client(auth.issue_key(live.app.state.store, "team-b")) as b:
        assert b.post("/v1/simulations", json=body).status_code == 202


@pytest.mark.parametrize("run", [{"dt_s": 5e-324}, {"dt_s": 1e-300}, {"dt_fraction_of_tc": 5e-324},
                                 {"dt_fraction_of_tc": 1e-300}])
def test_step_counts_beyond_counting_are_422_not_500(client, run):
    a, _, _ = client
    body = preset()
    body["run"].pop("dt_fraction_of_tc", None)
    body["run"].update(run)
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert problem["errors"][0]["field"] == "run." + next(iter(run))
    assert "finite" in problem["detail"]


def test_a_mass_below_half_a_particle_is_422(client):
    a, _, _ = client
    body = preset()
    body["scene"]["particles"] = {"psd": body["scene"]["particles"]["psd"], "total_mass_kg": 1e-300}
    problem = assert_problem(a.post("/v1/simulations", json=body), 422)
    assert problem["errors"][0]["field"] == "scene.particles.total_mass_kg"
