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


@pytest.mark.parametrize("content", [b"\x00\xff\xfe", b"{" * 5000, b'{"scene": ' * 200, b"nan", b"1e999999"])
def test_hostile_raw_bodies(api, content):
    client, _ = api
    check(client.post("/v1/simulations", content=content, headers={"content-type": "application/json"}))
