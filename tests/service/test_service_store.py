"""The JobStore contract on both backends: claims, leases, publication, reconciler, keys."""

from __future__ import annotations

import threading

import pytest

from service.store import IdempotencyConflict, TooManyActiveJobs, parse_job_id

REQ = {"scene": {"x": 1}}


def test_created_job_is_queued_with_a_uuid4_and_the_request(store):
    job, created = store.create_job("team-a", REQ, cost={"steps": 10}, now=100.0)
    assert created and job.state == "queued" and job.attempt == 0
    assert parse_job_id(job.id) == job.id
    again = store.get_job(job.id)
    assert again.request == REQ and again.cost == {"steps": 10} and again.created_at == 100.0


def test_another_tenant_cannot_see_or_cancel_a_job(store):
    job, _ = store.create_job("team-a", REQ)
    assert store.get_job(job.id, "team-b") is None
    assert store.request_cancel(job.id, "team-b") is None
    assert store.list_jobs("team-b") == []
    assert store.get_job(job.id, "team-a").state == "queued"


def test_idempotency_key_returns_the_first_job_and_refuses_another_body(store):
    first, created = store.create_job("team-a", REQ, idempotency_key="abc")
    again, created_again = store.create_job("team-a", dict(REQ), idempotency_key="abc")
    assert created and not created_again and again.id == first.id
    other_tenant, created_other = store.create_job("team-b", REQ, idempotency_key="abc")
    assert created_other and other_tenant.id != first.id
    with pytest.raises(IdempotencyConflict):
        store.create_job("team-a", {"scene": {"x": 2}}, idempotency_key="abc")


def test_active_job_limit_counts_queued_and_running_only(store):
    a, _ = store.create_job("t", REQ, max_active=2)
    store.create_job("t", REQ, max_active=2)
    with pytest.raises(TooManyActiveJobs) as refused:
        store.create_job("t", REQ, max_active=2)
    assert refused.value.active == 2
    store.request_cancel(a.id, "t")  # queued -> cancelled frees a slot
    store.create_job("t", REQ, max_active=2)
    assert store.count_active("t") == 2


def test_list_is_newest_first_and_pages_without_overlap(store):
    ids = [store.create_job("t", REQ, now=float(i))[0].id for i in range(5)]
    first = store.list_jobs("t", limit=2)
    assert [j.id for j in first] == [ids[4], ids[3]]
    second = store.list_jobs("t", limit=2, before=(first[-1].created_at, first[-1].id))
    assert [j.id for j in second] == [ids[2], ids[1]]
    store.request_cancel(ids[0], "t")
    assert [j.id for j in store.list_jobs("t", state="cancelled")] == [ids[0]]


def test_a_job_is_claimed_by_exactly_one_of_many_concurrent_workers(store):
    jobs = [store.create_job("t", REQ)[0].id for _ in range(6)]
    claimed: list[tuple[str, str]] = []
    lock = threading.Lock()

    def worker(name):
        while True:
            job = store.claim_next(name, lease_s=60, max_attempts=3)
            if job is None:
                return
            with lock:
                claimed.append((job.id, name))

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(j for j, _ in claimed) == sorted(jobs)  # each once, none twice
    assert all(store.get_job(j).attempt == 1 for j in jobs)


def test_claim_by_id_only_when_queued_or_lease_expired(store):
    job, _ = store.create_job("t", REQ)
    held = store.claim(job.id, "w1", lease_s=10, max_attempts=3, now=1000.0)
    assert held.state == "running" and held.lease_owner == "w1" and held.lease_expires_at == 1010.0
    assert store.claim(job.id, "w2", lease_s=10, max_attempts=3, now=1005.0) is None  # lease live
    taken = store.claim(job.id, "w2", lease_s=10, max_attempts=3, now=1011.0)  # lease expired
    assert taken.lease_owner == "w2" and taken.attempt == 2


def test_only_the_lease_holder_renews_and_publishes(store):
    job, _ = store.create_job("t", REQ)
    store.claim(job.id, "w1", lease_s=10, max_attempts=3, now=0.0)
    assert store.heartbeat(job.id, "w1", 1, 10, progress={"fraction": 0.25}, now=5.0).held
    assert store.get_job(job.id).lease_expires_at == 15.0
    store.claim(job.id, "w2", lease_s=10, max_attempts=3, now=20.0)  # w1's lease expired
    assert not store.heartbeat(job.id, "w1", 1, 10, now=21.0).held
    assert not store.finish(job.id, "w1", 1, "succeeded", result={"by": "w1"})
    assert store.finish(job.id, "w2", 2, "succeeded", result={"by": "w2"}, warnings=["w"])
    final = store.get_job(job.id)
    assert final.state == "succeeded" and final.result == {"by": "w2"} and final.warnings == ["w"]
    assert not store.finish(job.id, "w2", 2, "failed")  # a final state is final


def test_cancel_queued_at_once_running_by_flag(store):
    queued, _ = store.create_job("t", REQ)
    assert store.request_cancel(queued.id, "t").state == "cancelled"
    running, _ = store.create_job("t", REQ)
    store.claim(running.id, "w", 30, 3)
    flagged = store.request_cancel(running.id, "t")
    assert flagged.state == "running" and flagged.cancel_requested
    assert store.heartbeat(running.id, "w", 1, 30).cancel_requested


def test_reconciler_requeues_expired_leases_and_fails_after_max_attempts(store):
    job, _ = store.create_job("t", REQ)
    store.claim(job.id, "w1", lease_s=10, max_attempts=2, now=0.0)
    assert store.reconcile(max_attempts=2, now=5.0).requeued == ()  # lease still live
    assert store.reconcile(max_attempts=2, now=11.0).requeued == (job.id,)
    again = store.get_job(job.id)
    assert again.state == "queued" and again.lease_owner is None
    store.claim(job.id, "w2", lease_s=10, max_attempts=2, now=12.0)
    report = store.reconcile(max_attempts=2, now=30.0)
    assert report.failed == (job.id,)
    lost = store.get_job(job.id)
    assert lost.state == "failed" and "2 attempt" in lost.error["detail"]


def test_queued_jobs_never_sent_are_found_once_old_enough_until_marked_sent(store):
    """What a sender that died between storing a job and sending its message leaves: queued
    jobs with no sent_at. A parent with children is not one (its children are), nor a job
    whose cancel was asked, nor one that has run."""
    lone, _ = store.create_job("t", REQ, now=10.0)
    study, _ = store.create_job("t", REQ, kind="study", children=[(REQ, {}), (REQ, {})], now=11.0)
    first, second = store.children(study.id)
    cancelled, _ = store.create_job("t", REQ, now=12.0)
    store.request_cancel(cancelled.id, "t")
    ran, _ = store.create_job("t", REQ, now=13.0)
    store.claim(ran.id, "w", 30, 3, now=14.0)
    late, _ = store.create_job("t", REQ, now=50.0)
    assert store.get_job(lone.id).sent_at is None
    assert [j.id for j in store.unsent_jobs(stored_before=20.0)] == [lone.id, first.id, second.id]
    assert [j.id for j in store.unsent_jobs(stored_before=20.0, limit=1)] == [lone.id]
    store.mark_sent([], now=20.5)  # nothing to mark
    store.mark_sent([lone.id, first.id], now=21.0)
    assert store.get_job(lone.id).sent_at == 21.0
    assert [j.id for j in store.unsent_jobs(stored_before=60.0)] == [second.id, late.id]


def test_a_sqlite_store_from_before_sent_at_gets_the_column_and_its_queued_jobs_count_as_unsent(tmp_path):
    from service.store_sqlite import SqliteStore

    old = SqliteStore(tmp_path / "jobs.sqlite3")
    job, _ = old.create_job("t", REQ, now=1.0)
    old._query("ALTER TABLE jobs DROP COLUMN sent_at")  # the table as an older version made it
    old.close()
    store = SqliteStore(tmp_path / "jobs.sqlite3")
    try:
        assert store.get_job(job.id).sent_at is None
        assert [j.id for j in store.unsent_jobs(stored_before=2.0)] == [job.id]  # sent once more: harmless
    finally:
        store.close()


def test_reconciler_cancels_an_expired_job_whose_cancel_was_requested(store):
    job, _ = store.create_job("t", REQ)
    store.claim(job.id, "w", lease_s=1, max_attempts=3, now=0.0)
    store.request_cancel(job.id, "t")
    assert store.reconcile(max_attempts=3, now=2.0).cancelled == (job.id,)
    assert store.get_job(job.id).state == "cancelled"


def test_only_ended_jobs_are_deleted_and_only_by_their_tenant(store):
    queued, _ = store.create_job("t", REQ)
    running, _ = store.create_job("t", REQ)
    store.claim(running.id, "w", 30, 3)
    assert store.delete_ended(queued.id) == () and store.delete_ended(running.id, "t") == ()
    assert store.finish(running.id, "w", 1, "succeeded", result={})
    assert store.delete_ended(running.id, "someone-else") == ()
    assert store.get_job(running.id).state == "succeeded"
    assert store.delete_ended(running.id, "t") == (running.id,)
    assert store.get_job(running.id) is None and store.delete_ended(running.id, "t") == ()
    assert store.get_job(queued.id).state == "queued"


def test_a_study_is_deleted_with_its_jobs_once_all_have_ended(store):
    study, _ = store.create_job("t", REQ, kind="study", children=[(REQ, None), (REQ, None)])
    first, second = store.children(study.id)
    store.claim(first.id, "w", 30, 3)
    for job in (study, first, second):
        store.request_cancel(job.id, "t", now=5.0)
    assert store.ended_before(10.0) == []  # the study has ended, one of its jobs has not
    assert store.delete_ended(study.id, "t") == ()
    assert len(store.children(study.id)) == 2
    assert store.finish(first.id, "w", 1, "cancelled", now=6.0)
    assert [j.id for j in store.ended_before(10.0)] == [study.id]  # top-level jobs only
    assert store.ended_before(5.0) == []
    assert sorted(store.delete_ended(study.id)) == sorted([study.id, first.id, second.id])
    assert store.get_job(first.id) is None and store.children(study.id) == []


def test_ended_before_is_oldest_first_over_every_tenant(store):
    ids = []
    for i, tenant in enumerate(("a", "b", "a")):
        job, _ = store.create_job(tenant, REQ)
        store.request_cancel(job.id, tenant, now=10.0 - i)
        ids.append(job.id)
    store.create_job("a", REQ)  # queued: never
    assert [j.id for j in store.ended_before(100.0)] == ids[::-1]
    assert [j.id for j in store.ended_before(100.0, limit=1)] == [ids[2]]
    assert [j.id for j in store.ended_before(9.5)] == [ids[2], ids[1]]


def test_api_keys_map_to_tenants_until_revoked(store):
    store.add_api_key("abc123abc123", "team-a", "h" * 64)
    assert store.tenant_for_key_hash("h" * 64) == "team-a"
    assert store.tenant_for_key_hash("x" * 64) is None
    assert store.revoke_api_key(key_id="abc123abc123")
    assert store.tenant_for_key_hash("h" * 64) is None
    assert not store.revoke_api_key(key_hash="h" * 64)  # already revoked
    assert [k.tenant for k in store.list_api_keys()] == ["team-a"]


@pytest.mark.parametrize("text", ["", "abc", "../../etc/passwd", "00000000-0000-0000-0000-000000000000",
                                  "a8098c1a-f86e-11da-bd1a-00112444be1e",  # version 1
                                  "{6f9619ff-8b86-4d11-b42d-00c04fc964ff}", "6f9619ff8b864d11b42d00c04fc964ff"])
def test_parse_job_id_refuses_anything_but_a_uuid4_in_hyphenated_form(text):
    assert parse_job_id(text) is None


def test_parse_job_id_normalises_case():
    assert parse_job_id("6F9619FF-8B86-4D11-B42D-00C04FC964FF") == "6f9619ff-8b86-4d11-b42d-00c04fc964ff"
