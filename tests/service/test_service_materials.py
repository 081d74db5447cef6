"""Material cards (issue 26, section 4) over real HTTP, on both job stores: POST, GET, list
(labels, cursor), DELETE, idempotency, tenants; requests naming a card with
`scene.material.ref` (inline values winning, the card recorded in the stored request, which
outlives the card); a request without a ref stored exactly as before; the CLI verbs."""

from __future__ import annotations

import copy
import json

import pytest
from service_support import assert_problem, live_server_on, play_worker, tiny_request

from api_schemas import SimulationRequest
from service import auth

SAND = {"name": "Ottawa sand", "density_kg_m3": 2650,
        "psd": {"kind": "monodisperse", "radius_m": 0.004},
        "contact": {"normal": {"stiffness_n_m": 3e3, "damping_n_s_m": 0.3},
                    "rolling": {"stiffness_n_m": 1e2, "damping_n_s_m": 0.01, "friction": 0.1},
                    "walls": {"normal": {"stiffness_n_m": 4e3, "damping_n_s_m": 0.4}}},
        "provenance": {"source": "calibration", "calibration_id": "1b4e28ba-2fa1-41d2-883f-0016d3cca427",
                       "intervals": {"contact.rolling.friction": [0.08, 0.12]}}}
UNKNOWN = "7d3c1a52-9f0e-4b8a-a1c2-3e4f5a6b7c8d"


@pytest.fixture(params=["sqlite", "postgres"])
def server(request, tmp_path):
    with live_server_on(request.param, tmp_path, max_active_jobs_per_tenant=50) as live:
        yield live


def create(client, card=SAND, **headers) -> dict:
    response = client.post("/v1/materials", json=card, headers=headers)
    assert response.status_code == 201, response.text
    assert response.headers["location"] == f"/v1/materials/{response.json()['id']}"
    return response.json()


def by_ref(card_id: str, **material) -> dict:
    """tiny_request naming the card: no PSD and no contact of its own, the card's fill them."""
    body = tiny_request()
    body["scene"]["material"] = {"ref": card_id, **material}
    del body["scene"]["particles"]["psd"], body["scene"]["contact"]
    return body


def test_create_get_list_delete(server, a):
    card = create(a)
    assert card["name"] == "Ottawa sand" and card["labels"] == {}
    assert card["content"] == {"density_kg_m3": 2650.0, "psd": SAND["psd"], "contact": {
        "normal": {"stiffness_n_m": 3000.0, "damping_n_s_m": 0.3}, "rolling": SAND["contact"]["rolling"],
        "walls": {"normal": {"stiffness_n_m": 4000.0, "damping_n_s_m": 0.4}}}}
    assert card["provenance"] == SAND["provenance"] and card["links"] == {"self": f"/v1/materials/{card['id']}"}
    assert a.get(card["links"]["self"]).json() == card
    manual = create(a, {"name": "glass beads", "density_kg_m3": 2500})
    assert manual["provenance"] == {"source": "manual"} and manual["content"] == {"density_kg_m3": 2500.0}
    listed = a.get("/v1/materials").json()
    assert [item["id"] for item in listed["items"]] == [manual["id"], card["id"]] and listed["next_cursor"] is None
    first = a.get("/v1/materials", params={"limit": 1}).json()
    assert [item["id"] for item in first["items"]] == [manual["id"]]
    rest = a.get("/v1/materials", params={"limit": 1, "cursor": first["next_cursor"]}).json()
    assert [item["id"] for item in rest["items"]] == [card["id"]] and rest["next_cursor"] is None
    assert a.delete(card["links"]["self"]).status_code == 204
    assert_problem(a.get(card["links"]["self"]), 404)
    assert_problem(a.delete(card["links"]["self"]), 404)
    assert [item["id"] for item in a.get("/v1/materials").json()["items"]] == [manual["id"]]


def test_cards_are_validated_like_inline_values(a):
    bad = {**SAND, "psd": {"kind": "table", "radius_m": [0.001, 0.002], "cumulative_fraction": [0.0, 0.9],
                           "basis": "number"}}
    fields = [e["field"] for e in assert_problem(a.post("/v1/materials", json=bad), 422)["errors"]]
    assert fields == ["psd.cumulative_fraction[1]"]
    fields = [e["field"] for e in assert_problem(a.post("/v1/materials", json={**SAND, "name": ""}), 422)["errors"]]
    assert fields == ["name"]
    manual_with_id = {**SAND, "provenance": {"source": "manual", "calibration_id": UNKNOWN}}
    assert assert_problem(a.post("/v1/materials", json=manual_with_id), 422)["errors"][0]["field"] == \
        "provenance.calibration_id"
    assert_problem(a.get("/v1/materials", params={"bogus": 1}), 422)


def test_idempotency_and_labels(a):
    card = create(a, {**SAND, "labels": {"site": "dam-7"}}, **{"Idempotency-Key": "sand-1"})
    again = a.post("/v1/materials", json={**SAND, "labels": {"site": "dam-7"}}, headers={"Idempotency-Key": "sand-1"})
    assert again.status_code == 201 and again.headers["idempotent-replayed"] == "true"
    assert again.json() == card
    other = assert_problem(a.post("/v1/materials", json=SAND, headers={"Idempotency-Key": "sand-1"}), 422)
    assert other["material_id"] == card["id"]
    plain = create(a, {**SAND, "labels": {"site": "quarry"}})
    assert card["labels"] == {"site": "dam-7"}
    assert [c["id"] for c in a.get("/v1/materials", params={"label": "site:dam-7"}).json()["items"]] == [card["id"]]
    assert [c["id"] for c in a.get("/v1/materials", params={"label": "site:quarry"}).json()["items"]] == [plain["id"]]
    assert a.get("/v1/materials", params={"label": "site:none"}).json()["items"] == []
    assert assert_problem(a.get("/v1/materials", params={"label": "NOPE"}), 422)["errors"][0]["field"] == "label"


def test_another_tenants_card_is_unknown_everywhere(server, a, b):
    card = create(a)
    for response in (b.get(card["links"]["self"]), b.delete(card["links"]["self"])):
        assert assert_problem(response, 404)["detail"] == f"no material card {card['id']!r} for this API key"
    assert_problem(b.get("/v1/materials/not-a-uuid"), 404)
    assert b.get("/v1/materials").json()["items"] == []
    theirs = assert_problem(b.post("/v1/simulations", json=by_ref(card["id"])), 422)
    unknown = assert_problem(b.post("/v1/simulations", json=by_ref(UNKNOWN)), 422)
    assert [e["field"] for e in theirs["errors"]] == [e["field"] for e in unknown["errors"]] == ["scene.material.ref"]
    assert theirs["errors"][0]["message"].replace(card["id"], UNKNOWN) == unknown["errors"][0]["message"]
    malformed = assert_problem(b.post("/v1/simulations", json=by_ref("x")), 422)
    assert malformed["errors"][0]["field"] == "scene.material.ref"
    assert a.get(card["links"]["self"]).status_code == 200  # b's DELETE removed nothing
    # a sweep's (and a calibration's, a prediction's) scene is scene.scene
    sweep = {"scene": by_ref(UNKNOWN), "seeds": [1],
             "parameters": [{"path": "scene.contact.tangential.friction", "values": [0.3, 0.6]}]}
    problem = assert_problem(a.post("/v1/sweeps", json=sweep), 422)
    assert [e["field"] for e in problem["errors"]] == ["scene.scene.material.ref"]


def test_a_simulation_by_ref_stores_the_resolved_request_which_outlives_the_card(server, a):
    card = create(a)
    body = by_ref(card["id"], density_kg_m3=2000)  # inline density wins
    body["scene"]["contact"] = {"normal": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.2}, "rolling": None}
    job = a.post("/v1/simulations", json=body)
    assert job.status_code == 202, job.text
    store = server.app.state.store
    scene = store.get_job(job.json()["id"]).request["scene"]
    assert scene["material"] == {"density_kg_m3": 2000.0, "card": {
        "id": card["id"], "name": card["name"], "content": card["content"], "provenance": card["provenance"]}}
    assert scene["particles"] == {"psd": SAND["psd"], "count": 30}
    assert scene["contact"] == {"normal": {"stiffness_n_m": 2000.0, "damping_n_s_m": 0.2},  # inline blocks win
                                "walls": {"normal": {"stiffness_n_m": 4000.0, "damping_n_s_m": 0.4}}}  # rolling: off
    stored = store.get_job(job.json()["id"]).request
    assert SimulationRequest.model_validate(stored).as_json() == stored  # what the worker runs and result.json keeps
    play_worker(server, job.json()["id"])
    assert a.delete(card["links"]["self"]).status_code == 204
    assert store.get_job(job.json()["id"]).request == stored
    assert a.get(f"/v1/simulations/{job.json()['id']}").json()["state"] == "succeeded"
    assert a.get(f"/v1/simulations/{job.json()['id']}/result").status_code == 200
    # a stored request (with its card record, without the ref) is a valid body again, card or no card
    again = a.post("/v1/simulations", json=stored)
    assert again.status_code == 202 and store.get_job(again.json()["id"]).request == stored
    assert_problem(a.post("/v1/simulations", json=by_ref(card["id"])), 422)  # deleted: unknown


def test_a_study_and_a_sweep_resolve_their_scenes(server, a):
    card = create(a)
    study = a.post("/v1/studies", json={**by_ref(card["id"]), "levels_dt_fraction_of_tc": [0.05, 0.03]})
    assert study.status_code == 202, study.text
    store = server.app.state.store
    assert store.get_job(study.json()["id"]).request["scene"]["material"]["card"]["id"] == card["id"]
    sweep = {"scene": by_ref(card["id"]), "seeds": [1],
             "parameters": [{"path": "scene.material.density_kg_m3", "values": [2500, 2700]}]}
    made = a.post("/v1/sweeps", json=sweep)
    assert made.status_code == 202, made.text
    stored = store.get_job(made.json()["id"]).request["scene"]["scene"]
    assert stored["material"]["card"]["name"] == "Ottawa sand" and stored["particles"]["psd"] == SAND["psd"]
    densities = sorted(c.request["scene"]["material"]["density_kg_m3"] for c in store.children(made.json()["id"]))
    assert densities == [2500.0, 2700.0]
    scene = by_ref(card["id"])
    scene["scene"]["contact"] = {"tangential": {"stiffness_n_m": 2e2, "damping_n_s_m": 0.02, "friction": 0.5}}
    calibration = {"scene": scene, "parameters": [{"path": "scene.contact.tangential.friction", "min": 0.2, "max": 0.8}],
                   "measurements": [{"observable": "runout_m", "value": 0.1, "sigma": 0.01}], "budget": {"max_runs": 12}}
    made = a.post("/v1/calibrations", json=calibration)
    assert made.status_code == 202, made.text
    contact = store.get_job(made.json()["id"]).request["scene"]["scene"]["contact"]
    assert contact["normal"] == card["content"]["contact"]["normal"] and contact["tangential"]["friction"] == 0.5


def test_the_answers_validate_against_the_openapi_document(a):
    from tests.contract_support import validate

    doc = a.get("/openapi.json").json()
    card = create(a, {**SAND, "labels": {"site": "dam-7"}})
    validate(doc, "MaterialResource", card)
    validate(doc, "MaterialList", a.get("/v1/materials").json())
    validate(doc, "Problem", a.get("/v1/materials/" + UNKNOWN).json())
    operations = doc["paths"]["/v1/materials"]
    assert "201" in operations["post"]["responses"] and "200" in operations["get"]["responses"]
    assert "204" in doc["paths"]["/v1/materials/{material_id}"]["delete"]["responses"]
    assert "ref" in doc["components"]["schemas"]["Material"]["properties"]


# What `SimulationRequest.model_validate(tiny_request())` stored, and what the settled-column
# cache key hashed, before material cards existed (computed on the commit before them).
BEFORE_STORED = json.loads(
    '{"observables": {"runout": {"mass_fraction": 0.95}}, "outputs": ["runout", "profiles", "fields", "peaks"], '
    '"run": {"companion_run": false, "dt_fraction_of_tc": 0.02, "end_time_s": 0.1, "output_interval_s": 0.02, '
    '"rest": {"check_interval_s": 0.01, "kinetic_energy_ratio": 0.001, "min_time_factor": 3.0, '
    '"runout_tolerance_ratio": 0.05, "window_s": 0.2}, "seed": 1, "seeds": [], "settling": {"dt_fraction_of_tc": '
    '0.04, "friction": "scene", "kinetic_energy_ratio": 0.0001, "max_time_s": 0.2, "min_time_s": 0.05}, '
    '"stop_at_rest": true}, "scene": {"channel": {"height_m": 0.12, "length_m": 0.3, "reservoir_length_m": 0.05, '
    '"width_m": 0.04}, "contact": {"normal": {"damping_n_s_m": 0.2, "stiffness_n_m": 2000.0}, "tangential": '
    '{"damping_n_s_m": 0.02, "friction": 0.5, "stiffness_n_m": 200.0}}, "gravity_m_s2": 9.81, "material": '
    '{"density_kg_m3": 2000.0}, "particles": {"count": 30, "psd": {"kind": "monodisperse", "radius_m": 0.005}}}}')
BEFORE_SCENE_DUMP = json.loads(
    '{"channel": {"height_m": 0.12, "length_m": 0.3, "reservoir_length_m": 0.05, "width_m": 0.04}, "contact": '
    '{"normal": {"collision_time_s": null, "damping_n_s_m": 0.2, "restitution": null, "stiffness_n_m": 2000.0}, '
    '"rolling": null, "tangential": {"damping_n_s_m": 0.02, "friction": 0.5, "stiffness_n_m": 200.0}, "torsion": '
    'null, "walls": null}, "gravity_m_s2": 9.81, "material": {"density_kg_m3": 2000.0}, "particles": {"count": 30, '
    '"psd": {"kind": "monodisperse", "radius_m": 0.005}, "total_mass_kg": null}}')


def test_a_request_without_ref_is_stored_as_before(server, a):
    job = a.post("/v1/simulations", json=tiny_request())
    assert job.status_code == 202
    stored = server.app.state.store.get_job(job.json()["id"]).request
    assert json.dumps(stored, sort_keys=True) == json.dumps(BEFORE_STORED, sort_keys=True)
    scene = SimulationRequest.model_validate(tiny_request()).scene
    assert json.dumps(scene.model_dump(mode="json"), sort_keys=True) == json.dumps(BEFORE_SCENE_DUMP, sort_keys=True)


def test_the_settled_cache_key_ignores_the_card_record():
    from runout import settled_cache
    from runout.plan import plan

    plain = SimulationRequest.model_validate(tiny_request())
    body = copy.deepcopy(tiny_request())
    body["scene"]["material"]["card"] = {"id": UNKNOWN, "name": "x", "content": {"density_kg_m3": 2000},
                                         "provenance": {"source": "manual"}}
    carded = SimulationRequest.model_validate(body)
    assert carded.scene.material.card is not None
    assert settled_cache.key(plain, plan(plain), 1) == settled_cache.key(carded, plan(carded), 1)


def test_the_cli_verbs_against_a_live_server(server, tmp_path, capsys):
    from runout.interfaces.cli_service import main

    key = auth.issue_key(server.app.state.store, "team-cli")
    common = ["--url", server.url, "--api-key", key]
    path = tmp_path / "sand.json"
    path.write_text(json.dumps(SAND))
    assert main(["materials", "create", str(path), "--label", "site=dam-7", *common]) == 0
    card_id = capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["materials", "list", *common]) == 0
    listing = capsys.readouterr().out
    assert card_id in listing and "Ottawa sand" in listing and "calibration" in listing
    assert main(["materials", "list", "--json", "--label", "site=dam-7", *common]) == 0
    assert [c["id"] for c in json.loads(capsys.readouterr().out)["items"]] == [card_id]
    assert main(["materials", "show", card_id, *common]) == 0
    assert json.loads(capsys.readouterr().out)["labels"] == {"site": "dam-7"}
    assert main(["materials", "delete", card_id, *common]) == 0
    assert capsys.readouterr().out.strip() == f"deleted {card_id}"
    assert main(["materials", "show", card_id, *common]) == 2
    assert "404" in capsys.readouterr().err
    path.write_text(json.dumps({**SAND, "density_kg_m3": -1}))
    assert main(["materials", "create", str(path), *common]) == 2
    assert "density_kg_m3" in capsys.readouterr().err


HERTZ_CARD = {"name": "glass beads, reduced E", "density_kg_m3": 2500,
              "contact": {"model": "hertz_mindlin",
                          "hertz_mindlin": {"young_modulus_pa": 1e6, "poisson_ratio": 0.25, "restitution": 0.7,
                                            "sliding_friction": 0.3},
                          "rolling": {"stiffness_n_m": 1e2, "damping_n_s_m": 0.01, "friction": 0.1}},
              "provenance": {"source": "manual"}}


def test_a_hertz_mindlin_card_fills_in_its_law_and_another_model_inline_takes_only_its_friction_modes(server, a):
    card = create(a, HERTZ_CARD)
    assert card["content"]["contact"]["model"] == "hertz_mindlin"
    store = server.app.state.store
    psd = tiny_request()["scene"]["particles"]["psd"]  # the card has none
    body = by_ref(card["id"])  # no contact inline: the card's law, whole
    body["scene"]["particles"]["psd"] = psd
    job = a.post("/v1/simulations", json=body)
    assert job.status_code == 202, job.text
    contact = store.get_job(job.json()["id"]).request["scene"]["contact"]
    assert contact == HERTZ_CARD["contact"] | {"hertz_mindlin": {
        k: float(v) for k, v in HERTZ_CARD["contact"]["hertz_mindlin"].items()}, "rolling": {
        k: float(v) for k, v in HERTZ_CARD["contact"]["rolling"].items()}}
    # the linear law inline: the card's Hertz blocks stay out, its rolling spring comes in
    body = by_ref(card["id"])
    body["scene"]["particles"]["psd"] = psd
    body["scene"]["contact"] = {"model": "linear", **tiny_request()["scene"]["contact"]}
    job = a.post("/v1/simulations", json=body)
    assert job.status_code == 202, job.text
    contact = store.get_job(job.json()["id"]).request["scene"]["contact"]
    assert contact["model"] == "linear" and "hertz_mindlin" not in contact
    assert contact["normal"]["stiffness_n_m"] == 2e3 and contact["rolling"]["friction"] == 0.1
