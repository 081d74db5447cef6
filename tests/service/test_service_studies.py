"""`/v1/studies` over HTTP without workers: fan-out into jobs, limits, isolation, cancel."""

from __future__ import annotations

from service_support import one_active_job_server, two_tenants  # noqa: F401 (the server and clients fixtures)
from service_support import assert_problem, cancelled_with_its_jobs, tiny_request



def study_body(**extra):
    return {**tiny_request(), "levels_dt_fraction_of_tc": [0.05, 0.02], **extra}


def test_a_study_becomes_one_job_per_level_and_seed(server, clients):
    a, _ = clients
    response = a.post("/v1/studies", json=study_body(seeds=[1, 2]))
    assert response.status_code == 202, response.text
    study = response.json()
    assert study["state"] == "queued" and study["progress"]["jobs_total"] == 4
    pairs = [(j["dt_fraction_of_tc"], j["seed"]) for j in study["jobs"]]
    assert pairs == [(0.05, 1), (0.05, 2), (0.02, 1), (0.02, 2)]
    job = a.get(study["jobs"][0]["links"]["self"]).json()  # ordinary simulation jobs
    assert job["state"] == "queued" and job["cost"]["particles"] == 30
    assert study["cost"]["jobs"] == 4
    assert [s["id"] for s in a.get("/v1/studies").json()["items"]] == [study["id"]]
    # four jobs, but one study: the limit of one active job per tenant is now reached
    assert_problem(a.post("/v1/simulations", json=tiny_request()), 429)


def test_study_result_before_it_exists_is_409_and_others_get_404(server, clients):
    a, b = clients
    study = a.post("/v1/studies", json=study_body()).json()
    for suffix in ("/result", "/result.h5", "/plots/work_precision.png"):
        assert assert_problem(a.get(f"/v1/studies/{study['id']}{suffix}"), 409)["state"] == "queued"
        assert_problem(b.get(f"/v1/studies/{study['id']}{suffix}"), 404)
    assert_problem(b.get(f"/v1/studies/{study['id']}"), 404)
    assert_problem(b.delete(f"/v1/studies/{study['id']}"), 404)
    assert_problem(a.get(f"/v1/simulations/{study['id']}"), 404)  # a study is not a simulation
    assert_problem(a.get("/v1/studies/not-a-uuid"), 404)


def test_cancelling_a_study_cancels_its_jobs(server, clients):
    a, _ = clients
    study = a.post("/v1/studies", json=study_body()).json()
    cancelled_with_its_jobs(a, study)


def test_invalid_studies_are_refused_with_the_field(clients):
    a, _ = clients
    body = study_body()
    body["run"]["dt_s"] = 1e-5
    problem = assert_problem(a.post("/v1/studies", json=body), 422)
    assert "run.dt_s" in [e["field"] for e in problem["errors"]]
    problem = assert_problem(a.post("/v1/studies", json=study_body(levels_dt_fraction_of_tc=[0.05])), 422)
    assert problem["errors"][0]["field"] == "levels_dt_fraction_of_tc"
