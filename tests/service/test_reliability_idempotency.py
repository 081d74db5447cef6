"""A POST answered 503 (the broker down) can be retried with its Idempotency-Key (issue 32,
item 6): the failed job lets go of the key, so the retry, once the broker is back, stores
and queues a new job instead of replaying the failed one. A private redis-server on a
free port plays the broker, first absent, then started."""

from __future__ import annotations

import shutil

import pytest
from service_support import LiveServer, assert_problem, free_port, start_redis, tiny_request

from service.settings import Settings

REQ = {"scene": {"x": 1}}


def test_a_job_failed_at_dispatch_lets_go_of_its_key(store):
    first, _ = store.create_job("t", REQ, idempotency_key="k")
    assert store.fail_queued(first.id, {"title": "Broker unavailable"}, forget_idempotency_key=True)
    failed = store.get_job(first.id)
    assert failed.state == "failed" and failed.idempotency_key is None
    second, created = store.create_job("t", REQ, idempotency_key="k")
    assert created and second.id != first.id
    again, created_again = store.create_job("t", REQ, idempotency_key="k")
    assert not created_again and again.id == second.id
    third, _ = store.create_job("t", REQ, idempotency_key="other")
    assert store.fail_queued(third.id, {"title": "x"})  # without it, the key stays (and replays)
    assert store.get_job(third.id).idempotency_key == "other"


@pytest.mark.skipif(shutil.which("redis-server") is None, reason="no redis-server binary")
def test_a_503_can_be_retried_with_its_idempotency_key_once_the_broker_is_back(tmp_path):
    port = free_port()
    settings = Settings(data_dir=tmp_path / "d", allow_anonymous=True, broker_url=f"redis://127.0.0.1:{port}/0",
                        queue_name="runout-idempotency-test")
    headers = {"Idempotency-Key": "k-503"}
    redis_process = None
    with LiveServer(settings) as live, live.client() as anon:
        try:
            refused = anon.post("/v1/simulations", json=tiny_request(), headers=headers)
            assert assert_problem(refused, 503)["type"].endswith("broker-unavailable")
            [failed] = live.app.state.store.list_jobs("anonymous")
            assert failed.state == "failed"

            redis_process = start_redis(port, tmp_path)  # the broker is back
            retried = anon.post("/v1/simulations", json=tiny_request(), headers=headers)
            assert retried.status_code == 202, retried.text
            assert "idempotent-replayed" not in retried.headers
            job = retried.json()
            assert job["id"] != failed.id and job["state"] == "queued"
            assert live.app.state.store.get_job(job["id"]).sent_at is not None  # its message is in the broker

            replayed = anon.post("/v1/simulations", json=tiny_request(), headers=headers)
            assert replayed.status_code == 202 and replayed.headers["idempotent-replayed"] == "true"
            assert replayed.json()["id"] == job["id"]
        finally:
            if redis_process is not None:
                redis_process.kill()
                redis_process.wait(10)
