"""Liveness in the store and on the job resource: `updated_at` on every write, the lease
expiry, `progress.stale` (service/resources.py's documented rule) and `release`, the
hand-back of a job whose worker shuts down. Store tests run on SQLite and PostgreSQL."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from service.resources import is_stale, job_resource, stale_after_s
from service.store_sqlite import SqliteStore

REQ = {"scene": {}, "run": {"end_time_s": 1.0}}


def test_every_write_sets_updated_at(store):
    job, _ = store.create_job("t", REQ, now=100.0)
    assert job.updated_at == 100.0
    assert store.claim(job.id, "w", lease_s=10, max_attempts=3, now=110.0).updated_at == 110.0
    store.heartbeat(job.id, "w", 1, 10, progress={"fraction": 0.5}, now=112.5)
    beat = store.get_job(job.id)
    assert beat.updated_at == 112.5 and beat.lease_expires_at == 122.5
    store.heartbeat(job.id, "w", 1, 10, now=113.0)  # a beat without progress counts too
    assert store.get_job(job.id).updated_at == 113.0
    assert store.finish(job.id, "w", 1, "succeeded", result={}, now=120.0)
    done = store.get_job(job.id)
    assert done.updated_at == 120.0 and done.lease_expires_at is None


def test_a_lost_heartbeat_does_not_touch_updated_at(store):
    job, _ = store.create_job("t", REQ, now=0.0)
    store.claim(job.id, "w1", lease_s=10, max_attempts=3, now=1.0)
    store.claim(job.id, "w2", lease_s=10, max_attempts=3, now=20.0)  # w1's lease expired
    assert not store.heartbeat(job.id, "w1", 1, 10, now=21.0).held
    assert store.get_job(job.id).updated_at == 20.0


def test_release_hands_a_held_job_back_without_using_an_attempt(store):
    job, _ = store.create_job("t", REQ, now=0.0)
    store.claim(job.id, "w1", lease_s=10, max_attempts=3, now=1.0)
    store.heartbeat(job.id, "w1", 1, 10, progress={"fraction": 0.4, "eta_s": 3.0}, now=2.0)
    assert not store.release(job.id, "w2", 1, now=3.0)  # only the holder
    assert not store.release(job.id, "w1", 2, now=3.0)  # of its own attempt
    assert store.release(job.id, "w1", 1, now=3.0)
    back = store.get_job(job.id)
    assert (back.state, back.attempt, back.lease_owner, back.lease_expires_at, back.progress) == \
        ("queued", 0, None, None, None)
    assert back.updated_at == 3.0
    again = store.claim_next("w3", lease_s=10, max_attempts=1, now=4.0)  # max_attempts 1: still claimable
    assert again.id == job.id and again.attempt == 1
    assert not store.release(job.id, "w1", 1, now=5.0)  # w1 no longer holds it


def test_an_older_sqlite_store_gets_updated_at_added(tmp_path: Path):
    path = tmp_path / "old.sqlite3"
    conn = sqlite3.connect(path)
    conn.executescript("""
        CREATE TABLE jobs (id TEXT PRIMARY KEY, tenant TEXT NOT NULL, kind TEXT NOT NULL, state TEXT NOT NULL,
            request TEXT NOT NULL, progress TEXT, cost TEXT, created_at REAL NOT NULL, started_at REAL,
            finished_at REAL, attempt INTEGER NOT NULL DEFAULT 0, lease_owner TEXT, lease_expires_at REAL,
            error TEXT, result TEXT, warnings TEXT, idempotency_key TEXT,
            cancel_requested INTEGER NOT NULL DEFAULT 0, parent_id TEXT REFERENCES jobs (id),
            UNIQUE (tenant, idempotency_key));
        INSERT INTO jobs (id, tenant, kind, state, request, created_at)
            VALUES ('0b6c2f0e-5d7a-4b7e-9c1d-2f3a4b5c6d7e', 't', 'simulation', 'queued', '{}', 5.0);
    """)
    conn.close()
    store = SqliteStore(path)
    try:
        old = store.get_job("0b6c2f0e-5d7a-4b7e-9c1d-2f3a4b5c6d7e")
        assert old.state == "queued" and old.updated_at is None
        assert store.claim(old.id, "w", 10, 3, now=7.0).updated_at == 7.0
        SqliteStore(path).close()  # opening it again changes nothing
    finally:
        store.close()


def test_stale_means_a_running_job_whose_worker_is_overdue(store):
    interval = 0.5
    limit = stale_after_s(interval)
    assert limit == 2 * interval + 5.0
    job, _ = store.create_job("t", REQ, now=0.0)
    assert not is_stale(job, 1000.0, interval)  # queued: nobody owes a heartbeat
    store.claim(job.id, "w", lease_s=30, max_attempts=3, now=10.0)
    store.heartbeat(job.id, "w", 1, 30, progress={"fraction": 0.2, "eta_s": 8.0}, now=11.0)
    running = store.get_job(job.id)
    assert not is_stale(running, 11.0 + limit, interval)  # a slow job: at the limit, not past it
    assert is_stale(running, 11.0 + limit + 0.01, interval)  # a dead one: silent past it
    assert is_stale(running, running.lease_expires_at + 0.01, interval + 100.0)  # past the lease in any case
    store.finish(job.id, "w", 1, "failed", error={"detail": "x"}, now=12.0)
    assert not is_stale(store.get_job(job.id), 1e6, interval)  # ended jobs are never stale


def test_the_job_resource_shows_updated_at_the_lease_and_stale(store, tmp_path):
    job, _ = store.create_job("t", REQ, now=0.0)
    store.claim(job.id, "w", lease_s=30, max_attempts=3, now=10.0)
    store.heartbeat(job.id, "w", 1, 30, progress={"fraction": 0.2, "eta_s": 8.0}, now=11.0)
    running = store.get_job(job.id)
    live = job_resource(running, tmp_path, now=12.0, progress_interval_s=0.5)
    assert live["updated_at"] == "1970-01-01T00:00:11.000Z"
    assert live["lease_expires_at"] == "1970-01-01T00:00:41.000Z"
    assert live["progress"]["stale"] is False and live["progress"]["eta_s"] == 8.0
    dead = job_resource(running, tmp_path, now=30.0, progress_interval_s=0.5)
    assert dead["state"] == "running" and dead["progress"]["stale"] is True
    assert dead["progress"]["eta_s"] is None  # an ETA of a job nobody runs means nothing
    assert dead["progress"]["fraction"] == 0.2  # how far it got stays visible
