"""The published OpenAPI document over real HTTP: response models, media types, statuses and
headers per route, the bearer scheme; real answers validated against it with jsonschema."""

from __future__ import annotations

import pytest
from service_support import LiveServer, play_worker, tiny_request

from service.settings import Settings
from tests.contract_support import validate


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("openapi") / ".runout")) as live:
        yield live


@pytest.fixture(scope="module")
def doc(server):
    with server.client() as anonymous:
        return anonymous.get("/openapi.json").json()


def test_every_operation_has_typed_responses_and_problem_bodies(doc):
    for path, item in doc["paths"].items():
        for method, op in item.items():
            assert "default" in op["responses"], (method, path)
            for status, response in op["responses"].items():
                for media, content in response.get("content", {}).items():
                    assert content.get("schema"), (method, path, status, media)
                    if status.startswith(("4", "5")) or status == "default":
                        assert media == "application/problem+json", (method, path, status)
                        assert content["schema"] == {"$ref": "#/components/schemas/Problem"}
            assert not any(p["name"].lower() == "authorization" for p in op.get("parameters", [])), path
    assert "HTTPValidationError" not in doc["components"]["schemas"]


def test_statuses_headers_and_media_types_are_those_of_each_route(doc):
    ops = doc["paths"]
    post = ops["/v1/simulations"]["post"]["responses"]
    assert "200" not in post and set(post["202"]["headers"]) >= {"Location"}
    assert "Retry-After" in post["429"]["headers"] and "Retry-After" in post["503"]["headers"]
    assert post["202"]["links"]["GetJob"]["parameters"] == {"job_id": "$response.body#/id"}
    delete = ops["/v1/simulations/{job_id}"]["delete"]["responses"]
    assert {"202", "204"} <= set(delete) and "content" not in delete["204"]
    assert "WWW-Authenticate" in delete["401"]["headers"]
    assert "404" not in ops["/v1/simulations"]["get"]["responses"]
    for path, media in (("/v1/simulations/{job_id}/result.h5", "application/x-hdf5"),
                        ("/v1/simulations/{job_id}/plots/{name}.png", "image/png"),
                        ("/v1/studies/{study_id}/result.h5", "application/x-hdf5"),
                        ("/v1/studies/{study_id}/plots/{name}.png", "image/png")):
        assert list(ops[path]["get"]["responses"]["200"]["content"]) == [media], path
    refs = {path: ops[path]["get"]["responses"]["200"]["content"]["application/json"]["schema"]["$ref"]
            for path in ("/v1/simulations", "/v1/studies", "/v1/simulations/{job_id}", "/v1/studies/{study_id}")}
    assert [r.rsplit("/", 1)[1] for r in refs.values()] == ["JobList", "StudyList", "JobResource", "StudyResource"]
    # a study's study.json is a column's or a scene kind's (issue 27)
    study = ops["/v1/studies/{study_id}/result"]["get"]["responses"]["200"]["content"]["application/json"]["schema"]
    assert [r["$ref"].rsplit("/", 1)[1] for r in study["anyOf"]] == ["StudyResult", "KindStudyResult"]
    # a simulation's result.json is a column's or a bench-test kind's (issue 27)
    result = ops["/v1/simulations/{job_id}/result"]["get"]["responses"]["200"]["content"]["application/json"]
    assert [r["$ref"].rsplit("/", 1)[1] for r in result["schema"]["anyOf"]] == ["RunResult", "KindResult"]
    job = doc["components"]["schemas"]["JobResource"]["properties"]
    assert {"runs", "updated_at", "lease_expires_at", "progress"} <= set(job)
    assert "stale" in doc["components"]["schemas"]["Progress"]["properties"]


def test_bearer_security_scheme_is_declared(doc):
    scheme = doc["components"]["securitySchemes"]["bearerAuth"]
    assert scheme["type"] == "http" and scheme["scheme"] == "bearer"
    assert doc["paths"]["/v1/simulations"]["post"]["security"] == [{"bearerAuth": []}]
    assert "security" not in doc["paths"]["/healthz"]["get"]


def test_real_answers_validate_against_the_document(server, doc, a):
    with server.client() as anonymous:
        unauthorized = anonymous.get("/v1/simulations")
        assert unauthorized.status_code == 401 and unauthorized.headers["www-authenticate"]
        validate(doc, "Problem", unauthorized.json())
        validate(doc, "Health", anonymous.get("/healthz").json())
        validate(doc, "Readiness", anonymous.get("/readyz").json())
    with server.client("Basic abc") as wrong:  # a malformed header is still a 401
        assert wrong.get("/v1/simulations").status_code == 401
    created = a.post("/v1/simulations", json=tiny_request())
    assert created.status_code == 202 and created.headers["location"].endswith(created.json()["id"])
    validate(doc, "JobResource", created.json())
    job_id = created.json()["id"]
    validate(doc, "JobList", a.get("/v1/simulations", params={"limit": 1}).json())
    refused = a.get("/v1/simulations", params={"cursor": "!!"})
    assert refused.status_code == 422
    validate(doc, "Problem", refused.json())
    invalid = a.post("/v1/simulations", json={"scene": {}})
    assert invalid.status_code == 422
    validate(doc, "Problem", invalid.json())
    validate(doc, "PresetList", a.get("/v1/presets").json())
    validate(doc, "SimulationRequest", a.get(a.get("/v1/presets").json()["items"][0]["links"]["self"]).json())
    not_ready = a.get(f"/v1/simulations/{job_id}/result")
    assert not_ready.status_code == 409
    validate(doc, "Problem", not_ready.json())
    cancelled = a.delete(f"/v1/simulations/{job_id}")
    assert cancelled.status_code == 202
    validate(doc, "JobResource", cancelled.json())
    study = a.post("/v1/studies", json={**tiny_request(), "levels_dt_fraction_of_tc": [0.05, 0.03]})
    assert study.status_code == 202, study.text
    validate(doc, "StudyResource", study.json())
    validate(doc, "StudyList", a.get("/v1/studies").json())


def test_a_succeeded_job_resource_validates(server, doc, a):
    job_id = a.post("/v1/simulations", json=tiny_request()).json()["id"]
    play_worker(server, job_id)
    done = a.get(f"/v1/simulations/{job_id}").json()
    assert done["state"] == "succeeded"
    validate(doc, "JobResource", done)


def test_the_psd_tag_is_required_in_the_schema_as_the_api_requires_it():
    import tempfile

    from api_schemas import SimulationRequest, get_preset
    from service.app import create_app
    from service.settings import Settings

    from pathlib import Path

    schemas = create_app(Settings(data_dir=Path(tempfile.mkdtemp()))).openapi()["components"]["schemas"]
    assert schemas["MonodispersePsd"]["required"][0] == "kind" and schemas["TablePsd"]["required"][0] == "kind"
    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["particles"]["psd"].pop("kind")
    with pytest.raises(ValueError):
        SimulationRequest.model_validate(body)
