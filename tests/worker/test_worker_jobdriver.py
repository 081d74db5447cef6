"""The job driver's outcomes, with a scripted stand-in for the pipeline (fast, exact).

The end-to-end tests run the same driver on the real pipeline; here each branch
(success, guard failure, cancel, crash, lost lease, time limit) is forced on purpose.
"""

from __future__ import annotations

import json
import time
import types

import pytest
from service_support import tiny_request

from engine.errors import Cancelled, SimulationFailed
from worker import jobdriver
from service import artifacts
from service.store_sqlite import SqliteStore


class CountingStore(SqliteStore):
    """Counts heartbeats that carry progress."""

    progress_writes = 0

    def heartbeat(self, *args, progress=None, **kwargs):
        if progress is not None:
            self.progress_writes += 1
        return super().heartbeat(*args, progress=progress, **kwargs)


@pytest.fixture
def store(tmp_path):
    s = CountingStore(tmp_path / "jobs.sqlite3")
    yield s
    s.close()


@pytest.fixture
def root(tmp_path):
    return tmp_path / "artifacts"


def fake_pipeline(monkeypatch, run_request):
    module = types.SimpleNamespace(run_request=run_request, Cancelled=Cancelled)
    monkeypatch.setattr(jobdriver, "_pipeline", lambda: module)


def progress(fraction):
    return {"fraction": fraction, "simulated_time_s": fraction * 0.1, "end_time_s": 0.1, "steps": int(1000 * fraction),
            "wall_time_s": fraction, "eta_s": 1 - fraction, "phase": "collapse"}


def new_job(store, **cost):
    job, _ = store.create_job("t", tiny_request(), cost=cost or None)
    return job


def test_success_publishes_files_summary_and_warnings_once(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        assert request.scene.particles.count == 30  # the stored JSON, validated again
        for i in range(1, 1001):
            progress(globals()["progress"](i / 1000))
            assert not should_cancel()
        (out_dir / "plots").mkdir()
        (out_dir / "plots" / "runout.png").write_bytes(b"png")
        summary = {"runout": {"final_m": 0.2, "time_s": list(range(100))}, "warnings": ["soft contact"]}
        (out_dir / "result.json").write_text(json.dumps(summary))
        return summary

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    (root / f"{job.id}.tmp-0").mkdir(parents=True)  # leftover of a crashed attempt
    jobdriver.execute_job(store, job.id, root, "w1", lease_s=30, progress_interval_s=3600)
    done = store.get_job(job.id)
    assert done.state == "succeeded" and done.attempt == 1 and done.lease_owner is None
    assert done.result == {"runout": {"final_m": 0.2}, "warnings": ["soft contact"]}  # long series left out
    assert done.warnings == ["soft contact"] and done.progress["fraction"] == 1.0
    folder = artifacts.job_dir(root, job.id)
    assert json.loads((folder / "result.json").read_text())["runout"]["time_s"] == list(range(100))
    assert sorted(p.name for p in root.iterdir()) == [job.id]  # no temp dirs left
    assert store.progress_writes == 1  # 1000 callbacks, none due: only the flush after the run


def test_progress_reaches_the_store_when_due(monkeypatch, store, root):
    seen = []

    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        for i in range(1, 6):
            progress(globals()["progress"](i / 10))
            seen.append(store.get_job(job.id).progress["fraction"])
        return {}

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    jobdriver.execute_job(store, job.id, root, "w1", progress_interval_s=0.0)
    assert seen == [0.1, 0.2, 0.3, 0.4, 0.5]  # rising, stored as it came


def test_guard_failure_keeps_reason_and_diagnostics(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        (out_dir / "result.h5").write_bytes(b"half")
        raise SimulationFailed("overlap above 50% of the radius", quantity="max_overlap_ratio", time_s=0.031,
                               particle=7, diagnostics={"max_overlap_ratio": 0.61})

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    jobdriver.execute_job(store, job.id, root, "w1")
    failed = store.get_job(job.id)
    assert failed.state == "failed"
    assert failed.error["detail"] == "overlap above 50% of the radius"
    assert failed.error["quantity"] == "max_overlap_ratio" and failed.error["particle"] == 7
    assert failed.error["time_s"] == 0.031 and failed.error["diagnostics"] == {"max_overlap_ratio": 0.61}
    assert not root.exists() or list(root.iterdir()) == []  # nothing half-written is published


def test_cancel_flag_stops_the_run(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        store.request_cancel(job.id, "t")  # DELETE arrives while running
        for _ in range(1000):
            if should_cancel():
                raise Cancelled("asked to stop")
            time.sleep(0.01)
        raise AssertionError("never saw the cancel flag")

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    jobdriver.execute_job(store, job.id, root, "w1", progress_interval_s=0.02)
    assert store.get_job(job.id).state == "cancelled"


def test_unexpected_error_fails_cleanly_with_the_reason(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        raise OSError(28, "No space left on device")

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    jobdriver.execute_job(store, job.id, root, "w1")
    failed = store.get_job(job.id)
    assert failed.state == "failed" and "No space left on device" in failed.error["detail"]
    assert failed.error["exception"] == "OSError"


def test_a_worker_that_lost_its_lease_publishes_nothing(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        # this worker stalled past its lease; another one took the job over
        assert store.claim(job.id, "w2", lease_s=60, max_attempts=3, now=time.time() + 120)
        for _ in range(1000):
            if should_cancel():
                raise Cancelled("lease lost")
            time.sleep(0.01)
        raise AssertionError("never noticed the lost lease")

    fake_pipeline(monkeypatch, run)
    job = new_job(store)
    jobdriver.execute_job(store, job.id, root, "w1", progress_interval_s=0.02)
    now = store.get_job(job.id)
    assert now.state == "running" and now.lease_owner == "w2" and now.attempt == 2
    assert not artifacts.job_dir(root, job.id).exists()


def test_time_limit_from_the_cost_estimate_fails_the_job(monkeypatch, store, root):
    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        while not should_cancel():
            time.sleep(0.01)
        raise Cancelled("budget")

    fake_pipeline(monkeypatch, run)
    job = new_job(store, soft_time_limit_s=0.05)
    jobdriver.execute_job(store, job.id, root, "w1", progress_interval_s=0.01)
    failed = store.get_job(job.id)
    assert failed.state == "failed" and failed.error["type"].endswith("time-limit")


def test_a_job_that_is_not_claimable_is_left_alone(monkeypatch, store, root):
    fake_pipeline(monkeypatch, lambda *a, **k: pytest.fail("must not run"))
    job = new_job(store)
    store.request_cancel(job.id, "t")
    jobdriver.execute_job(store, job.id, root, "w1")
    assert store.get_job(job.id).state == "cancelled"


def test_a_study_is_assembled_only_when_its_jobs_ended_and_fails_naming_a_failed_one(monkeypatch, store, root):
    study, _ = store.create_job("t", {**tiny_request(), "levels_dt_fraction_of_tc": [0.05, 0.02]}, kind="study",
                                children=[({"run": {"dt_fraction_of_tc": 0.05, "seed": 1}}, None),
                                          ({"run": {"dt_fraction_of_tc": 0.02, "seed": 1}}, None)])
    first, second = store.children(study.id)
    jobdriver.execute_job(store, study.id, root, "w")
    assert store.get_job(study.id).state == "queued"  # jobs still queued: not assembled
    for child, state in ((first, "succeeded"), (second, "failed")):
        store.claim(child.id, "w", 30, 3)
        store.finish(child.id, "w", 1, state, error={"detail": "energy grew"} if state == "failed" else None)
    jobdriver.execute_job(store, study.id, root, "w")
    failed = store.get_job(study.id)
    assert failed.state == "failed" and second.id in failed.error["detail"]
    assert "energy grew" in failed.error["detail"] and first.id not in failed.error["detail"]


def test_the_lease_thread_leaves_no_connection_behind(monkeypatch, store, root):
    fake_pipeline(monkeypatch, lambda request, out_dir, progress=None, should_cancel=None: {})
    store.ping()
    before = len(store._connections)
    for _ in range(3):
        jobdriver.execute_job(store, new_job(store).id, root, "w1", lease_s=0.03)
    assert len(store._connections) == before
