"""GET/HEAD /v1/simulations/{id}/peaks.csv and /runout.csv over real HTTP: 409 before the
job succeeded, the files the writers produced after, 404 when peaks were not asked for."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from service_support import LiveServer, assert_problem, tiny_request

from runout.record import RunRecord
from runout.writers import write_all
from service import artifacts
from service.settings import Settings


@pytest.fixture
def server(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as live:
        yield live


def _record(peaks: bool) -> RunRecord:
    times = np.round(np.arange(0.0, 0.1 + 1e-9, 0.02), 10)
    runout = 0.05 + 0.4 * times
    summary = {"runout": {"final_m": float(runout[-1]), "time_s": times.tolist(),
                          "length_m": runout.tolist()}}
    if peaks:
        summary["peaks"] = {"vy": {"value_m_s": 0.8, "time_s": 0.04, "y_m": 0.07, "z_m": 0.01},
                            "vz": {"value_m_s": -0.5, "time_s": 0.02, "y_m": 0.03, "z_m": 0.02}}
    return RunRecord(request=tiny_request(), summary=summary, times_s=times, runout_m=runout,
                     front_m=runout + 0.01, furthest_m=runout + 0.02, energies={}).validate()


def _run_worker(server, job_id: str, record: RunRecord) -> None:
    """Claim the job, write its files with the real writers and publish, as the driver does."""
    store, root = server.app.state.store, server.app.state.settings.resolved_artifacts_dir
    job = store.claim(job_id, "test-worker", lease_s=60, max_attempts=3)
    write_all(record, artifacts.attempt_dir(root, job_id, job.attempt))
    artifacts.publish(root, job_id, job.attempt)
    assert store.finish(job_id, "test-worker", job.attempt, "succeeded", result=record.summary)


def _submit(client) -> str:
    response = client.post("/v1/simulations", json=tiny_request())
    assert response.status_code == 202, response.text
    return response.json()["id"]


def test_csv_exports_are_409_until_success_then_the_tables(server, a):
    job_id = _submit(a)
    for name in ("peaks.csv", "runout.csv"):
        assert assert_problem(a.get(f"/v1/simulations/{job_id}/{name}"), 409)["state"] == "queued"
        assert a.head(f"/v1/simulations/{job_id}/{name}").status_code == 409
    _run_worker(server, job_id, _record(peaks=True))
    result = a.get(f"/v1/simulations/{job_id}/result").json()

    peaks = a.get(f"/v1/simulations/{job_id}/peaks.csv")
    assert peaks.status_code == 200 and peaks.headers["content-type"].startswith("text/csv")
    assert f'filename="runout-{job_id}-peaks.csv"' in peaks.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(peaks.text)))
    assert {r["component"]: {k: float(v) for k, v in r.items() if k != "component"}
            for r in rows} == result["peaks"]

    runout = a.get(f"/v1/simulations/{job_id}/runout.csv")
    assert runout.status_code == 200 and runout.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(runout.text)))
    assert [float(r["time_s"]) for r in rows] == result["runout"]["time_s"]
    assert [float(r["runout_m"]) for r in rows] == result["runout"]["length_m"]
    assert list(rows[0]) == ["time_s", "runout_m", "front_m", "furthest_m"]

    head = a.head(f"/v1/simulations/{job_id}/runout.csv")
    assert head.status_code == 200 and head.content == b""
    assert head.headers["content-type"].startswith("text/csv")
    assert int(head.headers["content-length"]) == len(runout.content)


def test_peaks_csv_is_404_when_peaks_were_not_asked_for(server, a):
    job_id = _submit(a)
    _run_worker(server, job_id, _record(peaks=False))
    assert_problem(a.get(f"/v1/simulations/{job_id}/peaks.csv"), 404)
    assert a.head(f"/v1/simulations/{job_id}/peaks.csv").status_code == 404
    assert a.get(f"/v1/simulations/{job_id}/runout.csv").status_code == 200
    assert "peaks" not in json.loads(a.get(f"/v1/simulations/{job_id}/result").content)


def test_csv_exports_are_in_the_openapi_document(server):
    with server.client() as anonymous:
        paths = anonymous.get("/openapi.json").json()["paths"]
    for name in ("peaks.csv", "runout.csv"):
        assert "text/csv" in paths[f"/v1/simulations/{{job_id}}/{name}"]["get"]["responses"]["200"]["content"]
