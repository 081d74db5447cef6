"""An empty `cursor=` is refused like any cursor this API did not return (issue 31: the
published pattern forbids it, and schemathesis found five list endpoints accepting it)."""

from __future__ import annotations

import pytest
from service_support import LiveServer, assert_problem

from service import auth
from service.settings import Settings

LISTS = ("/v1/simulations", "/v1/studies", "/v1/sweeps", "/v1/calibrations", "/v1/predictions")


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("cursor") / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-c")) as client:
            yield client


@pytest.mark.parametrize("path", LISTS)
def test_an_empty_cursor_is_a_422_naming_it(client, path):
    body = assert_problem(client.get(path, params={"cursor": ""}), 422)
    assert body["errors"][0]["field"] == "cursor"
    assert client.get(path).status_code == 200


def test_the_published_cursor_pattern_refuses_the_empty_string(client):
    import re

    schema = client.get("/openapi.json").json()
    for path in LISTS:
        [cursor] = [p for p in schema["paths"][path]["get"]["parameters"] if p["name"] == "cursor"]
        pattern = cursor["schema"].get("pattern") or next(
            s["pattern"] for s in cursor["schema"].get("anyOf", []) if "pattern" in s)
        assert re.fullmatch(pattern, "") is None, path
