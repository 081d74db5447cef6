"""`/v1/studies` of a scene kind (issue 27) over HTTP: the ladder fans out into ordinary kind
simulations, the job driver runs them on the real engine (a tiny silo) and its last one
assembles study.json over the silo's observables, with its plot and study.h5."""

from __future__ import annotations

import h5py
import pytest
from service_support import LiveServer, tiny_kind_request

from api_schemas.study import KindStudyResult
from service import auth
from service.settings import Settings


@pytest.fixture
def live(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
            yield server, client


def test_a_silo_study_runs_its_levels_as_kind_jobs_and_is_assembled(live, tmp_path):
    from worker.jobdriver import execute_job

    server, a = live
    body = {**tiny_kind_request("hopper_discharge", end_time_s=0.4), "levels_dt_fraction_of_tc": [0.04, 0.02],
            "seeds": [1]}
    response = a.post("/v1/studies", json=body)
    assert response.status_code == 202, response.text
    study = response.json()
    assert len(study["jobs"]) == 2
    store, root = server.app.state.store, server.app.state.settings.resolved_artifacts_dir
    for child in study["jobs"]:
        assert store.get_job(child["id"]).request["outputs"] == []
        execute_job(store, child["id"], root, "test-worker")
    done = a.get(f"/v1/studies/{study['id']}").json()
    assert done["state"] == "succeeded", done["error"]
    result = KindStudyResult.model_validate(a.get(done["links"]["result"]).json())
    assert result.scene_kind == "hopper_discharge" and result.headline == "mass_flow_kg_s"
    runs = [a.get(f"/v1/simulations/{j['id']}/result").json()["discharge"]["mass_flow_kg_s"] for j in study["jobs"]]
    assert [lv.observables["mass_flow_kg_s"].value for lv in result.levels] == pytest.approx(runs)
    assert a.get(done["links"]["plots"]["work_precision"]).content[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "study.h5").write_bytes(a.get(done["links"]["result_h5"]).content)
    with h5py.File(tmp_path / "study.h5") as f:
        assert f["observables/mass_flow_kg_s/value"].shape == (2,)
