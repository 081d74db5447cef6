"""Hostile bodies over real HTTP (issue 32, item 1): the key is checked before the body is
parsed, a 4xx is small whatever the body holds (at most MAX_REPORTED_ERRORS errors listed,
the rest counted), every list is bounded before its items are validated, objects are
bounded while parsing, and parsing and validation run off the event loop. Latencies
under load are measured in benchmarks/bench_hostile_bodies.py, not asserted here."""

from __future__ import annotations

import asyncio
import json
import threading

import pytest
from service_support import LiveServer, assert_problem, tiny_request

from api_schemas import limits as L
from service import auth, strict
from service.problems import MAX_REPORTED_ERRORS
from service.settings import Settings

JSON = {"content-type": "application/json"}
ANSWER_BYTES_LIMIT = 64 * 1024


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    settings = Settings(data_dir=tmp_path_factory.mktemp("hostile") / ".runout", max_active_jobs_per_tenant=1000)
    with LiveServer(settings) as live:
        yield live


@pytest.fixture(scope="module")
def key(server):
    return auth.issue_key(server.app.state.store, "team-h")


@pytest.fixture
def a(server, key):
    with server.client(key) as client:
        yield client


def post(client, body: dict | bytes, path: str = "/v1/simulations"):
    content = body if isinstance(body, bytes) else json.dumps(body).encode()
    return client.post(path, content=content, headers=JSON)


def nothing_stored(server) -> bool:
    return server.app.state.store.list_jobs("team-h", limit=10) == []


def test_a_huge_invalid_list_is_one_small_422_naming_the_list(server, a):
    response = post(a, dict(tiny_request(), outputs=["zz"] * 150_000))
    body = assert_problem(response, 422)
    assert len(response.content) < ANSWER_BYTES_LIMIT
    assert [e["field"] for e in body["errors"]] == ["outputs"]
    assert body["errors"][0]["type"] == "too_long"
    assert str(int(L.OUTPUTS_LISTED.high)) in body["errors"][0]["message"]
    assert nothing_stored(server)


def test_a_list_within_its_bound_still_gets_its_own_rule(a):
    body = assert_problem(post(a, dict(tiny_request(), outputs=["runout", "runout"])), 422)
    assert body["errors"][0]["type"] == "duplicate"


def test_many_invalid_items_are_capped_and_counted(server, a):
    request = tiny_request()
    points = int(L.PSD_TABLE_POINTS.high)
    request["scene"]["particles"]["psd"] = {"kind": "table", "basis": "number",
                                            "radius_m": [-1.0] * points, "cumulative_fraction": [2.0] * points}
    response = post(a, request)
    body = assert_problem(response, 422)
    assert len(body["errors"]) == MAX_REPORTED_ERRORS
    assert body["errors_total"] == 2 * points
    assert f"{2 * points - MAX_REPORTED_ERRORS} more not shown" in body["detail"]
    assert body["errors"][0]["field"] == "scene.particles.psd.radius_m[0]"
    assert body["errors"][0]["allowed"] == "[1e-05, 0.5]"
    assert len(response.content) < ANSWER_BYTES_LIMIT
    assert nothing_stored(server)


@pytest.mark.parametrize("where", ["top", "nested"])
def test_an_object_with_too_many_members_is_refused_while_parsing(server, a, where):
    request = tiny_request()
    target = request if where == "top" else request["scene"]["channel"]
    target.update({f"k{i}": 1 for i in range(70_000)})
    response = post(a, request)
    body = assert_problem(response, 400)
    assert body["reason"] == "too_many_members" and str(strict.MAX_OBJECT_MEMBERS) in body["detail"]
    assert len(response.content) < ANSWER_BYTES_LIMIT
    assert nothing_stored(server)


def test_an_object_within_the_bound_gets_each_unknown_field_named(a):
    request = dict(tiny_request(), **{f"k{i}": 1 for i in range(30)})
    body = assert_problem(post(a, request), 422)
    assert body["errors_total"] == 30 and len(body["errors"]) == MAX_REPORTED_ERRORS
    assert {e["type"] for e in body["errors"]} == {"extra_forbidden"}


@pytest.mark.parametrize("path", ["/v1/simulations", "/v1/studies", "/v1/sweeps", "/v1/calibrations"])
def test_the_key_is_checked_before_the_body_is_parsed(server, path):
    """Without a key, a body that is not even JSON (or not JSON at all) is a 401: the body was
    not looked at (before, it was parsed first and answered 400)."""
    with server.client() as anonymous:
        for content in (b"{not json", json.dumps(dict(tiny_request(), outputs=["zz"] * 150_000)).encode()):
            response = anonymous.post(path, content=content, headers=JSON)
            assert_problem(response, 401)
        assert_problem(anonymous.post(path, content=b"{}", headers={"content-type": "text/plain"}), 401)


def test_parsing_and_validation_run_off_the_event_loop(server, a, monkeypatch):
    seen: list[tuple[str, bool]] = []
    checked = strict.checked_body

    def recording(*args):
        try:
            asyncio.get_running_loop()
            on_loop = True
        except RuntimeError:
            on_loop = False
        seen.append((threading.current_thread().name, on_loop))
        return checked(*args)

    monkeypatch.setattr(strict, "checked_body", recording)
    assert_problem(post(a, dict(tiny_request(), outputs=["zz"])), 422)
    assert seen and all(not on_loop for _, on_loop in seen), seen
