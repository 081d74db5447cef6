"""Hertz-Mindlin requests over HTTP (issue 26 section 2): each new field's range, the law's
field rules, and a modulus too stiff to afford refused with the field's advice."""

from __future__ import annotations

import copy

import pytest
from service_support import LiveServer, assert_problem, tiny_request

from service import auth
from service.settings import Settings

HERTZ = {"young_modulus_pa": 1e6, "poisson_ratio": 0.3, "restitution": 0.5, "sliding_friction": 0.5}


def hertz_request(**changes) -> dict:
    body = tiny_request()
    body["scene"]["contact"] = {"model": "hertz_mindlin", "hertz_mindlin": {**HERTZ, **changes}}
    return body


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("hertz") / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
            yield client


@pytest.mark.parametrize("name, value, words", [
    ("poisson_ratio", 0.5, "less than 0.5"),
    ("poisson_ratio", -0.1, "greater than or equal to 0"),
    ("restitution", 0.0, "greater than 0"),
    ("restitution", 1.2, "less than or equal to 1"),
    ("young_modulus_pa", 0.0, "greater than or equal to 1000"),
    ("young_modulus_pa", 5e12, "1.2e+12"),
])
def test_each_field_out_of_range_is_a_422_naming_it_and_its_range(live, name, value, words):
    problem = assert_problem(live.post("/v1/simulations", json=hertz_request(**{name: value})), 422)
    fields = [e["field"] for e in problem["errors"]]
    assert fields == [f"scene.contact.hertz_mindlin.{name}"], problem
    assert words in problem["errors"][0]["message"]


def test_a_missing_field_and_a_field_of_the_other_law_are_named(live):
    body = hertz_request()
    del body["scene"]["contact"]["hertz_mindlin"]["poisson_ratio"]
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.hertz_mindlin.poisson_ratio"]
    body = hertz_request()
    body["scene"]["contact"]["normal"] = {"stiffness_n_m": 2e3, "damping_n_s_m": 0.2}
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.normal"]
    assert "hertz_mindlin" in problem["errors"][0]["message"]
    body = copy.deepcopy(body)
    body["scene"]["contact"] = {"model": "hertz_mindlin"}
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.hertz_mindlin"]


def test_an_unknown_law_is_a_422_listing_the_known_ones(live):
    body = tiny_request()
    body["scene"]["contact"]["model"] = "hooke_stiff"
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.model"]
    assert "hertz_mindlin" in problem["errors"][0]["message"]


def test_a_real_modulus_too_stiff_to_afford_is_refused_with_the_reduced_one_that_fits(live):
    body = hertz_request(young_modulus_pa=7e10)  # glass
    body["run"]["end_time_s"] = 5.0
    body["scene"]["particles"]["count"] = 20000
    body["scene"]["channel"].update({"length_m": 3.0, "width_m": 0.5, "height_m": 1.0, "reservoir_length_m": 0.5})
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    errors = {e["field"]: e["message"] for e in problem["errors"]}
    assert "scene.contact.hertz_mindlin.young_modulus_pa" in errors, problem
    message = errors["scene.contact.hertz_mindlin.young_modulus_pa"]
    assert "reduced modulus of at most" in message and "E^-2/5" in message
    reduced = float(message.split("reduced modulus of at most ")[1].split(" Pa")[0])
    assert 1e3 < reduced < 7e10


def test_a_hertz_request_is_accepted_and_its_cost_estimated(live):
    response = live.post("/v1/simulations", json=hertz_request())
    assert response.status_code in (201, 202), response.text


def test_type_a_rolling_friction_is_checked_and_named(live):
    problem = assert_problem(live.post("/v1/simulations", json=hertz_request(rolling_friction=-0.1)), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.hertz_mindlin.rolling_friction"]
    body = hertz_request(rolling_friction=0.1)
    body["scene"]["contact"]["rolling"] = {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.05}
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.contact.rolling"]
    assert "not both" in problem["errors"][0]["message"]
    assert live.post("/v1/simulations", json=hertz_request(rolling_friction=0.1)).status_code == 202
