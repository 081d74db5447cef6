"""The OpenAPI document describes the rules across fields, and they are the ones enforced."""

from __future__ import annotations

import pytest
from service_support import LiveServer, assert_problem

from api_schemas import get_preset
from service import auth
from service.settings import Settings


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with LiveServer(Settings(data_dir=tmp_path_factory.mktemp("rules") / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
            yield client


def test_the_openapi_document_carries_the_rules_inherited_ones_included(live):
    schemas = live.get("/openapi.json").json()["components"]["schemas"]
    assert "output_interval_s < end_time_s" in schemas["RunControl"]["x-cross-field-rules"]
    study = schemas["StudyRequest"]["x-cross-field-rules"]
    assert "outputs are distinct" in study  # SimulationRequest's, inherited
    assert "levels_dt_fraction_of_tc are distinct" in study


def test_a_described_rule_is_the_one_enforced(live):
    body = get_preset("paper-mono-a1.1").as_json()
    body["run"]["output_interval_s"] = body["run"]["end_time_s"]
    problem = assert_problem(live.post("/v1/simulations", json=body), 422)
    assert [e["field"] for e in problem["errors"]] == ["run.output_interval_s"]
