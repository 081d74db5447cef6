"""Property-based fuzzing of the API from its OpenAPI schema (hypothesis, over real HTTP).

Every operation the schema lists is called with random path parameters and query values;
the request bodies are the schema's own examples (the seed's cases) with random
mutations: leaves replaced by arbitrary JSON (huge numbers, NaN, strings, nested
objects), keys deleted or added. Properties: never a 5xx, and every 4xx is a problem+json
body with the RFC 9457 members.
"""

from __future__ import annotations

import json
import re
from urllib.parse import quote

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from service_support import LiveServer

from service import auth
from service.settings import Settings

pytestmark = pytest.mark.slow

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                derandomize=True)


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    settings_ = Settings(data_dir=tmp_path_factory.mktemp("fuzz") / ".runout", max_active_jobs_per_tenant=10_000)
    with LiveServer(settings_) as live:
        key = auth.issue_key(live.app.state.store, "fuzzer")
        with live.client(key) as client:
            schema = client.get("/openapi.json").json()
            yield client, schema


def check(response: httpx.Response) -> None:
    assert response.status_code < 500, (response.status_code, response.text[:500])
    if response.status_code >= 400:
        assert response.headers["content-type"].startswith("application/problem+json"), response.text[:300]
        body = response.json()
        for member in ("type", "title", "status", "detail"):
            assert member in body, body
        assert body["status"] == response.status_code


json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
)
json_value = st.recursive(json_leaf, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)), max_leaves=8)


def paths_of(tree, prefix=()):
    """Every location in a JSON tree, for the mutations to pick from."""
    yield prefix
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from paths_of(value, prefix + (key,))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield from paths_of(value, prefix + (i,))


def mutate(tree, path, action, value):
    tree = json.loads(json.dumps(tree))
    if not path:
        return value
    parent = tree
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "delete":
        del parent[last]
    elif isinstance(parent, dict):
        parent[f"extra_{last}"] = value
    else:
        parent.append(value)
    return tree


@st.composite
def mutated_body(draw, examples):
    body = draw(st.sampled_from(examples))
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        path = draw(st.sampled_from(list(paths_of(body))))
        body = mutate(body, path, draw(st.sampled_from(["replace", "delete", "add"])), draw(json_value))
    return body


def dumps(body) -> bytes:
    """JSON as a careless client sends it (NaN and Infinity tokens included)."""
    return json.dumps(body, allow_nan=True).encode()


def test_fuzzed_simulation_bodies(api):
    client, schema = api
    examples = schema["components"]["schemas"]["SimulationRequest"]["examples"]

    @FUZZ
    @given(mutated_body(examples))
    def run(body):
        check(client.post("/v1/simulations", content=dumps(body), headers={"content-type": "application/json"}))

    run()


def test_fuzzed_study_bodies(api):
    client, schema = api
    examples = [{**e, "levels_dt_fraction_of_tc": [0.05, 0.02]}
                for e in schema["components"]["schemas"]["SimulationRequest"]["examples"]]

    @FUZZ
    @given(mutated_body(examples))
    def run(body):
        check(client.post("/v1/studies", content=dumps(body), headers={"content-type": "application/json"}))

    run()


path_text = st.one_of(st.uuids().map(str), st.text(alphabet=st.characters(codec="utf-8", exclude_characters="/?#"),
                                                   min_size=1, max_size=40))


def test_every_operation_with_random_parameters(api):
    client, schema = api
    operations = [(path, method.upper(), op) for path, item in schema["paths"].items()
                  for method, op in item.items() if method in ("get", "delete")]
    assert len(operations) >= 15

    @FUZZ
    @given(st.sampled_from(operations), st.data())
    def run(operation, data):
        path, method, op = operation
        url = re.sub(r"\{(\w+)\}", lambda m: quote(data.draw(path_text), safe=""), path)
        params = {p["name"]: data.draw(st.one_of(st.text(max_size=12), st.integers().map(str)))
                  for p in op.get("parameters", []) if p["in"] == "query"}
        check(client.request(method, url, params=params))

    run()


def check_project_problem(response: httpx.Response, status: int) -> dict:
    """A problem of this status with one of the project's types and an errors list."""
    check(response)
    body = response.json()
    assert response.status_code == status, body
    assert body["type"].startswith("urn:runout:problem:") and body["errors"], body
    return body


@pytest.mark.parametrize("content, status", [
    (b"\x00\xff\xfe", 400), (b"{" * 5000, 400), (b'{"scene": ' * 200, 400), (b"nan", 400), (b"1e999999", 422),
    (b'{"scene": "\xc3\x28"}', 400),          # invalid UTF-8
    (b"[" * 5000 + b"]" * 5000, 400),         # 5000-deep nesting
    (b'{"a": ' * 5000 + b"1" + b"}" * 5000, 400),
    (b"1" + b"0" * 5000, 400),                # 10^5000
    (b'{"run": {"end_time_s": -' + b"9" * 5000 + b"}}", 400),
])
@pytest.mark.parametrize("path", ["/v1/simulations", "/v1/studies"])
def test_hostile_raw_bodies(api, path, content, status):
    client, _ = api
    check_project_problem(client.post(path, content=content, headers={"content-type": "application/json"}), status)


ISSUE_10_VALUES = [
    (("scene", "particles", "count"), True), (("scene", "particles", "count"), "500"),
    (("scene", "particles", "psd", "radius_m"), "0.01"), (("run", "end_time_s"), float("nan")),
    (("run", "end_time_s"), float("inf")), (("run", "end_time_s"), float("-inf")),
    (("run", "seed"), True), (("run", "companion_run"), "yes"),
]


@pytest.mark.parametrize("where, value", ISSUE_10_VALUES, ids=[f"{'.'.join(w)}={v!r}" for w, v in ISSUE_10_VALUES])
def test_coerced_and_non_finite_values_are_refused_naming_the_field(api, where, value):
    client, schema = api
    for example in schema["components"]["schemas"]["SimulationRequest"]["examples"]:
        body = mutate(example, where, "replace", value)
        for path, sent in (("/v1/simulations", body), ("/v1/studies", {**body, "levels_dt_fraction_of_tc": [0.05, 0.02]})):
            response = client.post(path, content=dumps(sent), headers={"content-type": "application/json"})
            fields = [e["field"] for e in check_project_problem(response, 422)["errors"]]
            assert ".".join(where) in fields, fields


@pytest.mark.parametrize("content_type", [None, "text/plain", "application/x-www-form-urlencoded", "text/json"])
def test_bodies_not_declared_json_are_415(api, content_type):
    client, schema = api
    body = dumps(schema["components"]["schemas"]["SimulationRequest"]["examples"][0])
    for path in ("/v1/simulations", "/v1/studies"):
        response = client.post(path, content=body, headers={"content-type": content_type} if content_type else {})
        assert check_project_problem(response, 415)["errors"][0]["field"] == "content-type"


def test_unknown_query_parameters_on_list_operations(api):
    client, schema = api
    lists = {path: {p["name"] for p in op.get("parameters", []) if p["in"] == "query"}
             for path, item in schema["paths"].items() if path.startswith("/v1/") and "{" not in path
             for method, op in item.items() if method == "get"}
    assert {"/v1/simulations", "/v1/studies", "/v1/presets"} <= set(lists)

    @FUZZ
    @given(st.sampled_from(sorted(lists)), st.text(min_size=1, max_size=12))
    def run(path, name):
        response = client.get(path, params={name: "1"})
        if name in lists[path]:
            check(response)
            return
        assert name in [e["field"] for e in check_project_problem(response, 422)["errors"]]

    run()


def test_head_on_every_download_operation_is_never_405(api):
    client, schema = api
    downloads = [path for path, item in schema["paths"].items()
                 if "get" in item and ("/result" in path or "/plots/" in path)]
    families = {path.split("/")[2] for path in downloads}
    assert {"simulations", "studies", "sweeps", "calibrations", "predictions"} <= families
    with_h5 = {path.split("/")[2] for path in downloads if path.endswith("/result.h5")}
    assert with_h5 == {"simulations", "studies", "sweeps"}
    assert len(downloads) == 2 * len(families) + len(with_h5)  # each: /result, /plots/{name}.png (and /result.h5)

    @FUZZ
    @given(st.sampled_from(downloads), st.data())
    def run(path, data):
        url = re.sub(r"\{(\w+)\}", lambda m: quote(data.draw(path_text), safe=""), path)
        response = client.head(url)
        assert response.status_code in (404, 409) and response.content == b"", response.status_code

    run()
