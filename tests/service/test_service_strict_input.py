"""Strict input over real HTTP (issue 10): strict values, the JSON media type, bodies that
are not JSON, non-finite numbers, unknown query parameters, and HEAD on downloads."""

from __future__ import annotations

import json

import pytest
from service_support import PNG, LiveServer, assert_problem, play_worker, tiny_request

from service import auth
from service.settings import Settings
from service.strict import MAX_INTEGER_DIGITS, MAX_JSON_DEPTH

POSTS = ("/v1/simulations", "/v1/studies")
JSON = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    settings = Settings(data_dir=tmp_path_factory.mktemp("strict") / ".runout", max_active_jobs_per_tenant=1000)
    with LiveServer(settings) as live:
        yield live


@pytest.fixture(scope="module")
def a(server):
    with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
        yield client


def post(client, body, path="/v1/simulations"):
    """Post `body` (a dict, sent as Python's json writes it, NaN included, or raw bytes)."""
    content = body if isinstance(body, bytes) else json.dumps(body).encode()
    return client.post(path, content=content, headers=JSON)


def stored_requests(server) -> list[dict]:
    return [job.request for job in server.app.state.store.list_jobs("team-a", limit=1000)]


def study_of(body: dict) -> dict:
    return {**body, "levels_dt_fraction_of_tc": [0.05, 0.02]}


# --- strict values -----------------------------------------------------------------------

@pytest.mark.parametrize("where, value, allowed", [
    (("particles", "count"), True, "[1, 2e+06]"),
    (("particles", "count"), "500", "[1, 2e+06]"),
    (("particles", "psd", "radius_m"), "0.01", "[1e-05, 0.5]"),
])
@pytest.mark.parametrize("path", POSTS)
def test_no_bool_to_int_no_string_to_number(server, a, path, where, value, allowed):
    body = tiny_request()
    node = body["scene"]
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    before = stored_requests(server)
    problem = assert_problem(post(a, body if path == POSTS[0] else study_of(body), path), 422)
    [error] = [e for e in problem["errors"] if e["field"] == "scene." + ".".join(where)]
    assert error["in"] == "body" and error["allowed"] == allowed and error["type"] in ("int_type", "float_type")
    assert stored_requests(server) == before  # refused, not stored as count 1


def test_an_integer_is_a_valid_float(a):
    body = tiny_request()
    body["run"]["end_time_s"] = 1
    body["scene"]["material"]["density_kg_m3"] = 2000
    response = post(a, body)
    assert response.status_code == 202, response.text
    assert a.get(response.headers["location"]).json()["cost"]["particles"] == 30


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_refused_as_non_finite(a, token):
    text = json.dumps(tiny_request()).replace('"end_time_s": 0.1', f'"end_time_s": {token}')
    assert token in text
    problem = assert_problem(post(a, text.encode()), 422)
    [error] = [e for e in problem["errors"] if e["field"] == "run.end_time_s"]
    assert error["type"] == "finite_number" and error["allowed"] == "(0, 100]"
    assert error["message"].startswith("Input should be a finite number")
    assert "less than or equal" not in problem["detail"]


# --- media type --------------------------------------------------------------------------

@pytest.mark.parametrize("content_type", [None, "text/plain", "application/x-www-form-urlencoded",
                                          "application/jsonx", "multipart/form-data; boundary=x"])
@pytest.mark.parametrize("path", POSTS)
def test_a_body_that_is_not_declared_json_is_415_naming_the_header(a, path, content_type):
    headers = {"content-type": content_type} if content_type else {}
    response = a.post(path, content=json.dumps(study_of(tiny_request())).encode(), headers=headers)
    problem = assert_problem(response, 415)
    assert problem["type"] == "urn:runout:problem:unsupported-media-type"
    assert "Content-Type: application/json" in problem["detail"]
    assert problem["errors"][0]["field"] == "content-type" and problem["errors"][0]["in"] == "header"


def test_json_with_a_charset_parameter_is_accepted(a):
    response = a.post("/v1/simulations", content=json.dumps(tiny_request()).encode(),
                      headers={"content-type": "Application/JSON; charset=utf-8"})
    assert response.status_code == 202, response.text


# --- bodies that are not JSON ------------------------------------------------------------

def nested(depth: int) -> bytes:
    return b'{"a": ' * depth + b"1" + b"}" * depth


MALFORMED = [
    (b'{"scene": "\xff\xfe"}', "invalid_utf8"),
    (b"\x00\xff\xfe", "invalid_utf8"),
    (b"[" * 5000 + b"]" * 5000, "nesting_too_deep"),
    (nested(5000), "nesting_too_deep"),
    (nested(MAX_JSON_DEPTH + 1), "nesting_too_deep"),
    (b'{"scene": {"particles": {"count": 1' + b"0" * 5000 + b"}}}", "integer_too_long"),
    (b"1" + b"0" * 5000, "integer_too_long"),
    (b"{not json", "json_syntax"),
    (b'{"scene": 1,}', "json_syntax"),
]


@pytest.mark.parametrize("content, reason", MALFORMED, ids=[f"{r}-{i}" for i, (_, r) in enumerate(MALFORMED)])
@pytest.mark.parametrize("path", POSTS)
def test_a_body_that_is_not_json_is_400_with_a_reason(a, path, content, reason):
    problem = assert_problem(post(a, content, path), 400)
    assert problem["type"] == "urn:runout:problem:malformed-body" and problem["reason"] == reason
    [error] = problem["errors"]
    assert error["field"] == "body" and error["in"] == "body" and error["type"] == reason
    assert error["message"] == problem["detail"]


def test_the_limits_themselves_are_still_json(a):
    body = tiny_request()
    body["scene"]["particles"]["count"] = 10 ** (MAX_INTEGER_DIGITS - 1)  # a number: the field says why not
    problem = assert_problem(post(a, body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.particles.count"]
    deep = nested(MAX_JSON_DEPTH - 1)  # parsed, then refused by the model
    assert assert_problem(post(a, deep), 422)["type"] == "urn:runout:problem:validation-error"


# --- query parameters --------------------------------------------------------------------

@pytest.mark.parametrize("path, known", [
    ("/v1/simulations", "created_after, created_before, cursor, kind, label, limit, parent, state"),
    ("/v1/studies", "created_after, created_before, cursor, label, limit, state"),
    ("/v1/sweeps", "created_after, created_before, cursor, label, limit, state"),
    ("/v1/presets", "no query parameters")])
def test_unknown_query_parameters_are_refused_on_lists(a, path, known):
    problem = assert_problem(a.get(path, params={"limit": 5, "limt": 5, "sort": "asc"}), 422)
    assert problem["type"] == "urn:runout:problem:validation-error"
    errors = {e["field"]: e for e in problem["errors"]}
    assert set(errors) == ({"limt", "sort"} if path != "/v1/presets" else {"limit", "limt", "sort"})
    assert errors["limt"]["in"] == "query" and errors["limt"]["type"] == "extra_forbidden"
    assert known in errors["limt"]["message"]
    assert a.get(path, params={"limit": 5} if path != "/v1/presets" else {}).status_code == 200


def test_unknown_query_parameters_are_refused_everywhere_under_v1(a):
    job = post(a, tiny_request()).json()
    assert_problem(a.get(f"/v1/simulations/{job['id']}", params={"verbose": 1}), 422)
    assert_problem(a.post("/v1/simulations", params={"dry_run": "true"}, json=tiny_request()), 422)
    assert a.get("/healthz", params={"probe": 1}).status_code == 200  # probes may add what they like


# --- HEAD --------------------------------------------------------------------------------

def test_head_on_downloads_answers_like_get_without_a_body(server, a):
    job = post(a, tiny_request()).json()
    for suffix in ("/result", "/result.h5", "/plots/runout.png"):
        head = a.head(f"/v1/simulations/{job['id']}{suffix}")
        assert head.status_code == 409 and head.content == b""
        assert head.headers["content-type"].startswith("application/problem+json")
    play_worker(server, job["id"])
    for suffix, media_type in (("/result", "application/json"), ("/result.h5", "application/x-hdf5"),
                               ("/plots/runout.png", "image/png")):
        get, head = (a.request(method, f"/v1/simulations/{job['id']}{suffix}") for method in ("GET", "HEAD"))
        assert get.status_code == head.status_code == 200 and head.content == b""
        assert head.headers["content-type"] == get.headers["content-type"] == media_type
        assert int(head.headers["content-length"]) == len(get.content) > 0
        assert head.headers.get("content-disposition") == get.headers.get("content-disposition")
    assert a.get(f"/v1/simulations/{job['id']}/plots/runout.png").content == PNG
    missing = a.head(f"/v1/simulations/{job['id']}/plots/missing.png")
    assert missing.status_code == 404 and missing.content == b""


def test_head_on_study_downloads_is_not_405(a):
    study = post(a, study_of(tiny_request()), "/v1/studies").json()
    for suffix in ("/result", "/result.h5", "/plots/work_precision.png"):
        head = a.head(f"/v1/studies/{study['id']}{suffix}")
        assert head.status_code == 409 and head.content == b""


def test_head_routes_stay_out_of_the_openapi_document(a):
    schema = a.get("/openapi.json").json()
    methods = {method for item in schema["paths"].values() for method in item}
    assert "head" not in methods
    for path in ("/v1/simulations/{job_id}/result", "/v1/simulations/{job_id}/result.h5",
                 "/v1/simulations/{job_id}/plots/{name}.png", "/v1/studies/{study_id}/result.h5"):
        assert set(schema["paths"][path]) == {"get"}
    ids = [op["operationId"] for item in schema["paths"].values() for op in item.values()]
    assert len(ids) == len(set(ids))
