"""Fairness between tenants end to end (issue 32, item 5): tenant A's sweep of 12 runs is
queued first, tenant B's one small job after it; with one worker B's job starts before
all but at most two of A's runs (it waited behind A's whole sweep under the old FIFO).

Through the embedded default (`runout serve`: the local runner claims from the store) and
through Celery (`runout serve --no-worker` + `runout worker` over the real Redis, a queue
of its own: the broker's FIFO holds A's 12 messages before B's; a message is a token that
runs the store's fair choice). Asserted on the order of started_at, not on wall-clock times."""

from __future__ import annotations

import uuid

import pytest
from service_support import (REDIS_URL, ServiceProcesses, redis_answers, tiny_request, wait_until)

from service import auth

pytestmark = pytest.mark.slow

RUNS = 12  # 4 friction values x 3 seeds


def sweep_body():
    return {"scene": tiny_request(), "parameters": [{"path": "scene.contact.tangential.friction",
                                                     "values": [0.3, 0.4, 0.5, 0.6]}], "seeds": [1, 2, 3]}


@pytest.fixture(params=["embedded", "celery"])
def service(request, tmp_path):
    data_dir = tmp_path / ".runout"
    if request.param == "embedded":
        processes = ServiceProcesses(data_dir)
    else:
        if not redis_answers():
            pytest.skip(f"Redis does not answer at {REDIS_URL}")
        env = {"RUNOUT_BROKER_URL": REDIS_URL, "RUNOUT_QUEUE_NAME": f"runout-test-{uuid.uuid4().hex[:10]}"}
        processes = ServiceProcesses(data_dir, env, serve_args=["--no-worker"], worker=True)
    processes.start()
    yield processes
    processes.stop()


def test_bs_small_job_starts_before_most_of_as_sweep(service):
    import httpx

    store = service.store()
    key_b = auth.issue_key(store, "team-b")
    a = httpx.Client(base_url=service.url, headers={"Authorization": f"Bearer {service.key}"}, timeout=30)
    b = httpx.Client(base_url=service.url, headers={"Authorization": f"Bearer {key_b}"}, timeout=30)
    try:
        response = a.post("/v1/sweeps", json=sweep_body())
        assert response.status_code == 202, response.text
        sweep = response.json()
        response = b.post("/v1/simulations", json=tiny_request(seed=7))
        assert response.status_code == 202, response.text
        job_b = response.json()

        wait_until(lambda: b.get(f"/v1/simulations/{job_b['id']}").json()["state"] == "succeeded", 300, 0.2,
                   what=f"B's job (log {service.log})")
        started_b = store.get_job(job_b["id"]).started_at
        runs = store.children(sweep["id"])
        assert len(runs) == RUNS
        before_b = [r.id for r in runs if r.started_at is not None and r.started_at < started_b]
        # one A run (the one running when B arrived) and perhaps the next; not A's whole sweep
        assert len(before_b) <= 2, (len(before_b), service.log_tail())
        # and A's sweep still completes, every run once
        wait_until(lambda: a.get(f"/v1/sweeps/{sweep['id']}").json()["state"] == "succeeded", 600, 0.5,
                   what=f"A's sweep (log {service.log})")
        assert all(r.state == "succeeded" and r.attempt == 1 for r in store.children(sweep["id"]))
    finally:
        a.close()
        b.close()
        store.close()
