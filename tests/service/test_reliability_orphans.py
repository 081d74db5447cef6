"""Files left by attempts that lost their lease (issue #32, item 2): an attempt removes only
its own files, so what a stalled attempt leaves once the job has been taken over is
removed by the reconciler's retention pass when the job has ended, never while it is
active, and never what an ensemble's gathering still reads."""

from __future__ import annotations

from service_support import tiny_request

from service import artifacts, retention
from service.settings import Settings
from service.store_sqlite import SqliteStore


def leave(root, job_id, attempt):
    """What an attempt that lost its lease leaves: its directory, checkpoint and frames."""
    artifacts.attempt_dir(root, job_id, attempt).mkdir(parents=True)
    (artifacts.attempt_dir(root, job_id, attempt) / "result.json").write_text("{}")
    checkpoint = artifacts.checkpoint_path(root, job_id, attempt)
    checkpoint.write_bytes(b"state")
    checkpoint.with_name(checkpoint.name + ".frames.h5").write_bytes(b"frames")


def names(root, job_id):
    return sorted(p.name for p in root.iterdir() if p.name.startswith(job_id))


def test_leftovers_of_lost_attempts_go_once_their_job_has_ended_never_before(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout")
    root = settings.resolved_artifacts_dir
    root.mkdir(parents=True)
    store = SqliteStore(tmp_path / "jobs.sqlite3")
    try:
        ended, _ = store.create_job("t", tiny_request())
        store.claim(ended.id, "w1", 60, 3)
        store.finish(ended.id, "w1", 1, "succeeded")
        artifacts.job_dir(root, ended.id).mkdir()  # its published result
        leave(root, ended.id, 1)

        active, _ = store.create_job("t", tiny_request(seed=2))
        store.claim(active.id, "w1", 60, 3)
        leave(root, active.id, 1)  # attempt 2 may still have to resume from it

        ensemble, _ = store.create_job("t", tiny_request(seed=3), children=[({"run": {"index": 0}}, None)])
        (run,) = store.children(ensemble.id)
        store.claim(run.id, "w1", 60, 3)
        store.finish(run.id, "w1", 1, "succeeded")  # the run has ended, its simulation not gathered yet
        artifacts.outcome_path(root, run.id, 1).write_bytes(b"outcome")
        artifacts.frames_path(root, ensemble.id, 1).write_bytes(b"frames")
        leave(root, run.id, 1)

        gone = "0b8a1c52-5a8e-4c1e-9d57-3f2a6b0c9e11"  # a job deleted while a stalled attempt still wrote
        leave(root, gone, 2)

        removed = retention.remove_orphans(store, root)

        assert names(root, ended.id) == [ended.id]
        assert names(root, active.id) == sorted([f"{active.id}.tmp-1", f"{active.id}.checkpoint-1",
                                                 f"{active.id}.checkpoint-1.frames.h5"])
        assert names(root, run.id) == [f"{run.id}.outcome-1"]  # the gathering reads it
        assert names(root, ensemble.id) == [f"{ensemble.id}.frames-1.h5"]
        assert names(root, gone) == []
        assert f"{ended.id}.tmp-1" in removed and not any(name.startswith(active.id) for name in removed)

        store.claim(ensemble.id, "w1", 60, 3)
        store.finish(ensemble.id, "w1", 1, "failed")  # gathered (failed): its run's files go too
        retention._next_orphan_sweep[0] = 0.0
        assert retention.sweep(store, settings) == ()  # retention off: the pass still removes orphans
        assert names(root, run.id) == [] and names(root, ensemble.id) == []
        assert len(names(root, active.id)) == 3
    finally:
        store.close()
