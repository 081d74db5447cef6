"""Two workers on one job (issue #32, item 2): an attempt that stalls past its lease and
wakes up after the next attempt took the job over must neither lock that attempt out nor
remove its files, must stop quietly (no failure recorded), and the job succeeds once.

- End to end: `runout serve` (embedded) with 2 worker processes; the lease owner is
  SIGSTOPped once it has checkpointed past 15%, the reconciler re-queues the job when the
  lease expires, the other worker claims attempt 2 and resumes, then the stalled process
  is SIGCONTed. Before, attempt 2 failed at once with `BlockingIOError ... unable to lock
  file` (the frames file was shared by every attempt and the stalled one held it open),
  and with outputs ["runout"] the woken attempt removed attempt 2's `<id>.tmp-2`.
- A file lock held by another process (h5py: BlockingIOError) re-queues the job, counting
  the attempt, instead of failing it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import types

import h5py
import numpy as np
import pytest
from service_support import ServiceProcesses, lease_pid, medium_request, tiny_request, wait_until, watch

from engine.errors import Cancelled
from service import artifacts
from service.store_sqlite import SqliteStore
from worker import jobdriver

ENDED = ("succeeded", "failed", "cancelled")
LEASE_S = 4
END_TIME_S, OUTPUT_INTERVAL_S = 30.0, 0.1
PROBE = "probe-of-the-test"


def files_of(root, job_id) -> list[str]:
    return sorted(p.name for p in root.iterdir() if p.name.startswith(job_id))


@pytest.mark.slow
@pytest.mark.parametrize("outputs", [["runout"], ["runout", "profiles", "fields"]],
                         ids=["runout-only", "streamed-frames"])
def test_a_worker_stalled_past_its_lease_wakes_up_and_the_job_succeeds_once(tmp_path, outputs):
    env = {"RUNOUT_WORKER_CONCURRENCY": "2", "RUNOUT_LEASE_S": str(LEASE_S), "RUNOUT_RECONCILE_INTERVAL_S": "1"}
    service = ServiceProcesses(tmp_path / ".runout", env).start()
    root = service.data_dir / "artifacts"
    store = service.store()
    stalled = None
    try:
        with service.client() as client:
            body = medium_request(end_time_s=END_TIME_S)
            body["run"]["output_interval_s"] = OUTPUT_INTERVAL_S
            body["outputs"] = outputs
            job_id = client.submit(body)["id"]

            def checkpointed_past_15_percent():
                row = store.get_job(job_id)
                fraction = (row.progress or {}).get("fraction") or 0.0
                return row if (row.state == "running" and row.attempt == 1 and fraction >= 0.15
                               and any(root.glob(f"{job_id}.checkpoint*"))) else None

            row = wait_until(checkpointed_past_15_percent, 240, 0.05, what="attempt 1 checkpointed past 15%")
            stalled = lease_pid(row.lease_owner)
            os.kill(stalled, signal.SIGSTOP)  # stalls past its lease, holding whatever it has open

            def attempt_2_under_way():
                now = store.get_job(job_id)
                if now.state in ENDED:
                    return now  # (before the fix: failed at once, the frames file locked by attempt 1)
                fraction = (now.progress or {}).get("fraction") or 0.0
                taken = now.state == "running" and now.attempt == 2 and lease_pid(now.lease_owner) != stalled
                return now if (taken and fraction > row.progress["fraction"]
                               and artifacts.attempt_dir(root, job_id, 2).is_dir()) else None

            taken = wait_until(attempt_2_under_way, 120, 0.05, what="attempt 2 to claim the job and go on")
            if taken.state not in ENDED:  # a probe in attempt 2's directory: published with it unless removed
                (artifacts.attempt_dir(root, job_id, 2) / PROBE).write_text("attempt 2 was here")
            os.kill(stalled, signal.SIGCONT)
            final = watch(client, job_id, timeout_s=240)[-1]
            assert final["state"] == "succeeded", (final["error"], service.log_tail())
            assert final["attempt"] == 2 and final["error"] is None
            # attempt 2's directory was never removed under it (before: by the woken attempt's clean-up;
            # the writers made it again, so only the probe tells)
            assert (artifacts.job_dir(root, job_id) / PROBE).is_file()
            result = client.result(job_id)
            assert result["cost"]["resumed_from_checkpoint_at_s"] > 0.0  # attempt 2 went on from attempt 1's
            times = result["runout"]["time_s"]
            assert len(times) == round(END_TIME_S / OUTPUT_INTERVAL_S) + 1 and times[-1] == pytest.approx(END_TIME_S)
            assert times == sorted(set(times))  # every output once: complete, nothing twice
            if "fields" in outputs:
                h5 = client.download_h5(job_id, tmp_path / "result.h5")
                with h5py.File(h5, "r") as f:
                    assert np.allclose(f["fields/time_s"][()], times)
                    assert f["fields/vy_m_s"].shape[0] == len(times)

        # the woken attempt noticed, stopped without a word in the job, and took only its own files
        log = lambda: service.log.read_text(errors="replace")  # noqa: E731
        wait_until(lambda: f"job {job_id} attempt 1 ended None" in log(), 60, 0.2, what="attempt 1 to stop")
        assert f"job {job_id} attempt 1 lost its lease" in log()
        assert log().count(f"job {job_id} attempt 2 ended succeeded") == 1
        assert f"job {job_id} failed" not in log() and "unable to lock file" not in log()
        assert store.get_job(job_id).state == "succeeded"
        wait_until(lambda: files_of(root, job_id) == [job_id], 90, 0.2, what="only the result left")
    finally:
        if stalled is not None:
            try:
                os.kill(stalled, signal.SIGCONT)
            except ProcessLookupError:
                pass
        store.close()
        service.stop()


# -- a lock held by another process: re-queued, not failed --------------------------------

def hold_lock(path) -> subprocess.Popen:
    """Another process holding an HDF5 lock on `path` (h5py's flock) until its stdin closes."""
    holder = subprocess.Popen(
        [sys.executable, "-c", f"import h5py, sys; f = h5py.File({str(path)!r}, 'w'); print('held', flush=True); "
                               "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    return holder


def test_a_file_locked_by_another_process_requeues_the_job_instead_of_failing_it(monkeypatch, tmp_path):
    store = SqliteStore(tmp_path / "jobs.sqlite3")
    root = tmp_path / "artifacts"
    root.mkdir()
    y, z = np.linspace(0.0, 0.1, 5), np.linspace(0.0, 0.05, 4)
    holders = []

    def run(request, out_dir, progress=None, should_cancel=None, prior_study=None, checkpoint=None):
        from runout.writers.h5frames import FrameStream

        if not holders:  # the first attempt: another process holds the file it streams to
            holders.append(hold_lock(checkpoint.frames_path))
        stream = FrameStream(checkpoint.frames_path)
        try:
            stream.append_fields(0.0, y, z, *(np.zeros((4, 5)),) * 3)  # h5py: BlockingIOError while held
        finally:
            stream.close()
        if should_cancel():
            raise Cancelled("stop")
        return {"runout": {"final_m": 0.1}}

    monkeypatch.setattr(jobdriver, "_pipeline", lambda: types.SimpleNamespace(run_request=run, Cancelled=Cancelled))
    try:
        job, _ = store.create_job("t", tiny_request())
        claimed = store.claim(job.id, "w1", 30, 3)
        assert jobdriver.run_claimed(store, claimed, root, "w1", lease_s=30) is None
        after = store.get_job(job.id)
        assert after.state == "running" and after.error is None, after.error  # not failed
        report = store.reconcile(max_attempts=3)  # its lease was ended at once: re-queued now
        assert job.id in report.requeued and store.get_job(job.id).state == "queued"
        holders[0].stdin.close()
        holders[0].wait(30)
        jobdriver.execute_job(store, job.id, root, "w2", lease_s=30)  # attempt 2 runs it
        done = store.get_job(job.id)
        assert (done.state, done.attempt, done.error) == ("succeeded", 2, None)
        assert files_of(root, job.id) == [job.id]
    finally:
        for holder in holders:
            if holder.poll() is None:
                holder.stdin.close()
                holder.wait(30)
        store.close()
