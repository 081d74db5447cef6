"""Downloads racing a DELETE of the ended job, over real HTTP (issue #32, item 13).

A DELETE renames the result directory away and removes it while downloads of its files
are in flight. Each download must answer either 404 (problem+json) or 200 with the whole
file, never 500: before, a file that vanished between the endpoint's check and the
response opening it gave 500 (`RuntimeError: File at path ... does not exist`), 4 of 20
downloads in the measurement of the issue.
"""

from __future__ import annotations

import json
import os
import threading
from collections import Counter

import httpx
import pytest
from service_support import LiveServer, tiny_request

from service import artifacts, auth
from service.settings import Settings

ROUNDS = 12
DOWNLOADS = 20  # per round, all at once with the DELETE
FILES = {  # download path -> file in the result directory
    "result.h5": "result.h5",
    "result": "result.json",
    "runout.csv": "runout.csv",
    "peaks.csv": "peaks.csv",
    "plots/runout.png": "plots/runout.png",
}


def published(server, job_id: str) -> dict[str, bytes]:
    """Claim the job and publish result files the way the job driver does; their bytes."""
    store = server.app.state.store
    root = server.app.state.settings.resolved_artifacts_dir
    job = store.claim(job_id, "test-worker", lease_s=60, max_attempts=3)
    out = artifacts.attempt_dir(root, job_id, job.attempt)
    (out / "plots").mkdir(parents=True)
    contents = {
        "result.h5": os.urandom(2 << 20),  # large enough to be mid-transfer when the DELETE comes
        "result.json": json.dumps({"runout": {"final_m": 0.123}}).encode(),
        "runout.csv": b"time_s,runout_m,front_m,furthest_m\n0,0,0,0\n" * 2000,
        "peaks.csv": b"component,value_m_s,time_s,y_m,z_m\nvy,1,0.1,0.2,0.01\n",
        "plots/runout.png": b"\x89PNG\r\n\x1a\n" + os.urandom(200_000),
    }
    for name, data in contents.items():
        (out / name).write_bytes(data)
    artifacts.publish(root, job_id, job.attempt)
    assert store.finish(job_id, "test-worker", job.attempt, "succeeded", result={"runout": {"final_m": 0.123}})
    return contents


@pytest.fixture
def server(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout", max_active_jobs_per_tenant=100)) as live:
        yield live


def test_downloads_racing_a_delete_answer_404_or_the_whole_file_never_500(server):
    key = auth.issue_key(server.app.state.store, "team-a")
    seen: Counter = Counter()
    clients = [server.client(key) for _ in range(DOWNLOADS)]
    try:
        with server.client(key) as control:
            for round_ in range(ROUNDS):
                job = control.post("/v1/simulations", json=tiny_request(seed=round_ + 1)).json()
                contents = published(server, job["id"])
                url = f"/v1/simulations/{job['id']}"
                targets = [list(FILES)[i % len(FILES)] for i in range(DOWNLOADS)]
                answers: list = [None] * DOWNLOADS
                start = threading.Barrier(DOWNLOADS + 1)

                def download(i: int) -> None:
                    method = "HEAD" if i % 7 == 6 else "GET"
                    start.wait()
                    try:
                        answers[i] = (method, clients[i].request(method, f"{url}/{targets[i]}"))
                    except httpx.HTTPError as exc:  # a torn transfer is a failure too
                        answers[i] = (method, exc)

                threads = [threading.Thread(target=download, args=(i,)) for i in range(DOWNLOADS)]
                for t in threads:
                    t.start()
                start.wait()
                deleted = control.delete(url)
                for t in threads:
                    t.join(60)
                assert deleted.status_code == 204, deleted.text
                for i, (method, answer) in enumerate(answers):
                    assert isinstance(answer, httpx.Response), f"{targets[i]}: {answer!r}"
                    seen[(method, answer.status_code)] += 1
                    assert answer.status_code in (200, 404), (targets[i], answer.status_code, answer.text[:300])
                    if answer.status_code == 404:
                        assert answer.headers["content-type"].startswith("application/problem+json")
                        assert method == "HEAD" or answer.json()["status"] == 404
                    elif method == "GET":
                        assert answer.content == contents[FILES[targets[i]]], targets[i]  # the whole file
                    else:
                        assert int(answer.headers["content-length"]) == len(contents[FILES[targets[i]]])
                assert control.get(url).status_code == 404
    finally:
        for client in clients:
            client.close()
    print("DOWNLOADS-RACING-DELETE", json.dumps({f"{m} {s}": n for (m, s), n in sorted(seen.items())}))
