"""Over HTTP, a PSD table in percent is one 422 error on the field that names the fix, and a
sieve table whose finest sieve passes some material is accepted (issue 31 section 2)."""

from __future__ import annotations

import pytest
from service_support import LiveServer, assert_problem, tiny_request

from service import auth
from service.settings import Settings

RADII = [0.004, 0.0045, 0.005, 0.0055, 0.006]


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("psd") / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-p")) as client:
            yield client


def _with_table(fractions: list[float]) -> dict:
    body = tiny_request()
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": RADII, "cumulative_fraction": fractions,
                                         "basis": "mass"}
    return body


def test_a_table_in_percent_is_one_error_naming_the_fix(client):
    problem = assert_problem(client.post("/v1/simulations", json=_with_table([0, 3, 50, 80, 100])), 422)
    assert problem["errors_total"] == 1
    [error] = problem["errors"]
    assert error["field"] == "scene.particles.psd.cumulative_fraction"
    assert "fractions 0..1" in error["message"] and "divide every entry by 100" in error["message"]


def test_a_sieve_table_whose_finest_sieve_passes_3_percent_is_accepted(client):
    response = client.post("/v1/simulations", json=_with_table([0.03, 0.3, 0.5, 0.8, 1.0]))
    assert response.status_code == 202, response.text


def test_the_published_description_says_how_the_finer_part_is_treated(client):
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    text = schemas["TablePsd"]["properties"]["cumulative_fraction"]["description"]
    assert "finest sieve" in text and "left out" in text and "percent" in text
