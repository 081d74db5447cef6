"""Shutdown and liveness with real processes and real signals: `runout serve` (embedded)
and the Celery `runout worker`, a real job mid-run, the job resource over HTTP.

- SIGTERM to the server (or Ctrl-C, SIGINT to its process group): it exits 0, no process
  of its tree survives, no "leaked semaphore" and no traceback in its output; the running
  job was checkpointed and handed back (queued, the attempt not used) and the next start
  resumes it from that checkpoint. The same holds after SIGKILL to the server, which can
  clean up nothing: its orphaned worker notices, hands the job back and exits.
- A worker that cannot stop (SIGSTOPped) is killed when the grace is up: the job is left
  `running` under its lease, and the next start re-queues it when the lease expires and
  finishes it.
- A SIGKILLed worker's job turns `progress.stale: true` (frozen `updated_at`, no ETA) while
  it is still `running`, before its lease expires.
- The Celery worker on SIGTERM does a warm shutdown: it finishes the running job, then exits
  0 with no pool process left.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
import uuid
from datetime import datetime
from pathlib import Path

import pytest
from service_support import (REDIS_URL, ServiceProcesses, lease_pid, medium_request, redis_answers, wait_until,
                             watch)

pytestmark = pytest.mark.slow

ENDED = ("succeeded", "failed", "cancelled")


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a live process, None once it is gone (a zombie is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] in ("Z", "X") else (fields[0], int(fields[1]))


def descendants(pid: int) -> set[int]:
    """Every live process below `pid` (from /proc)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (stat := _proc_stat(int(entry))) is not None:
            parents[int(entry)] = stat[1]
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def survivors(pids: set[int]) -> set[int]:
    return {p for p in pids if _proc_stat(p) is not None}


def start_service(tmp_path: Path, **env: str) -> ServiceProcesses:
    return ServiceProcesses(tmp_path / ".runout", env).start()


def stored_job(service, job_id: str):
    """The job's store row, read directly."""
    store = service.store()
    try:
        return store.get_job(job_id)
    finally:
        store.close()


def running_mid_collapse(service, job_id: str, timeout_s: float = 120.0):
    """The store row once the job is running in its collapse phase."""
    def collapsing():
        row = stored_job(service, job_id)
        return row if row.state == "running" and (row.progress or {}).get("phase") == "collapse" else None

    return wait_until(collapsing, timeout_s, 0.05, what="job in its collapse")


def stop_mid_run(service, client, sig: int, *, group: bool = False, hang_worker: bool = False) -> dict:
    """Submit a job, send `sig` to `runout serve` (or its process group) while the job is
    mid-collapse (having SIGSTOPped its worker first with `hang_worker`); check that no
    process of its tree is left and its output is clean. What happened."""
    job = client.submit(medium_request(end_time_s=20.0))
    row = running_mid_collapse(service, job["id"])
    if hang_worker:
        os.kill(lease_pid(row.lease_owner), signal.SIGSTOP)  # a hung worker: it cannot hand anything back
    api = service.processes["api"]
    tree = descendants(api.pid)
    assert tree, "the embedded server has no worker process"
    started = time.monotonic()
    os.killpg(api.pid, sig) if group else os.kill(api.pid, sig)
    rc = api.wait(120)
    took = time.monotonic() - started
    service.processes.clear()
    with contextlib.suppress(AssertionError):
        wait_until(lambda: not survivors(tree), 30, 0.1, what="the server's children to exit")
    assert not survivors(tree), f"processes left behind: {survivors(tree)}"
    log = service.log.read_text(errors="replace")
    assert "leaked semaphore" not in log and "Traceback" not in log, service.log_tail()
    return {"row": stored_job(service, job["id"]), "exit_status": rc, "shutdown_s": round(took, 2)}


def report(name: str, **figures) -> None:
    print(f"SHUTDOWN {name} {json.dumps(figures)}")


HOW = {"sigterm-to-the-server": (signal.SIGTERM, False, 0),
       "ctrl-c-to-the-process-group": (signal.SIGINT, True, 0),
       # no clean-up possible in the server: its orphaned worker notices and hands back itself
       "sigkill-to-the-server": (signal.SIGKILL, False, -signal.SIGKILL)}


@pytest.mark.parametrize("how", list(HOW))
def test_a_stop_signal_hands_the_running_job_back_and_leaves_no_process(tmp_path, how):
    # checkpoints only at shutdown: the default interval (60 s) is longer than the run so far
    service = start_service(tmp_path, RUNOUT_CHECKPOINT_INTERVAL_S="60", RUNOUT_SHUTDOWN_GRACE_S="20")
    try:
        with service.client() as client:
            sig, group, status = HOW[how]
            stopped = stop_mid_run(service, client, sig, group=group)
            assert stopped["exit_status"] == status, service.log_tail()
            row = stopped["row"]
            checkpoint = service.data_dir / "artifacts" / f"{row.id}.checkpoint-1"  # attempt 1's
            assert (row.state, row.attempt, row.lease_owner) == ("queued", 0, None), row
            assert checkpoint.exists(), service.log_tail()
            assert "handed back to the queue (checkpoint written)" in service.log.read_text()

            service.start()  # the next start resumes it
            final = watch(client, row.id, timeout_s=300)[-1]
            assert final["state"] == "succeeded", service.log_tail()
            assert final["attempt"] == 1  # the interrupted attempt did not count
            resumed = client.result(row.id)["cost"]["resumed_from_checkpoint_at_s"]
            assert resumed is not None and resumed > 0.0
            assert not checkpoint.exists()
            report(how, exit_status=stopped["exit_status"], shutdown_s=stopped["shutdown_s"],
                   job_after_shutdown=row.state, resumed_from_checkpoint_at_s=resumed, final_state=final["state"],
                   final_attempt=final["attempt"])
    finally:
        service.stop()


def test_a_worker_that_does_not_stop_within_the_grace_is_killed_and_its_job_is_requeued_later(tmp_path):
    service = start_service(tmp_path, RUNOUT_SHUTDOWN_GRACE_S="2")
    try:
        with service.client() as client:
            stopped = stop_mid_run(service, client, signal.SIGTERM, hang_worker=True)
            assert stopped["exit_status"] == 0, service.log_tail()
            row = stopped["row"]
            assert "still busy after the 2.0 s grace; killing it" in service.log.read_text()
            assert row.state == "running" and row.attempt == 1  # under the dead worker's lease
            service.start()  # the reconciler re-queues it once the lease (3 s here) has expired
            seen = watch(client, row.id, timeout_s=300)
            assert seen[-1]["state"] == "succeeded", service.log_tail()
            assert seen[-1]["attempt"] == 2
            report("hung-worker", grace_s=2, exit_status=stopped["exit_status"], shutdown_s=stopped["shutdown_s"],
                   job_after_shutdown=row.state, final_state=seen[-1]["state"], final_attempt=seen[-1]["attempt"])
    finally:
        service.stop()


def _epoch(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def test_a_killed_workers_job_is_marked_stale_before_its_lease_expires(tmp_path):
    # a lease much longer than the stale limit (2 x 0.2 s + 5 s) so that both are seen apart
    service = start_service(tmp_path, RUNOUT_LEASE_S="12")
    try:
        with service.client() as client:
            job = client.submit(medium_request(end_time_s=20.0))
            row = running_mid_collapse(service, job["id"])
            alive = [client.get(job["id"]) for _ in range(10)]
            assert all(j["state"] == "running" and j["progress"]["stale"] is False for j in alive), alive
            assert alive[-1]["updated_at"] and _epoch(alive[-1]["lease_expires_at"]) > _epoch(alive[-1]["updated_at"])
            assert alive[-1]["progress"]["eta_s"] is not None

            os.kill(lease_pid(row.lease_owner), signal.SIGKILL)
            killed_at = time.time()

            def stale():
                current = client.get(job["id"])
                return current if current["progress"]["stale"] else None

            dead = wait_until(stale, 60, 0.1, what="the job to be marked stale")
            assert dead["state"] == "running" and dead["attempt"] == 1  # not yet re-queued
            assert _epoch(dead["updated_at"]) <= killed_at  # frozen since the kill
            assert time.time() < _epoch(dead["lease_expires_at"])  # told before the lease ran out
            assert dead["progress"]["eta_s"] is None
            stale_after_kill_s = time.time() - killed_at

            seen = watch(client, job["id"], timeout_s=300)  # the lease expires, a new worker resumes it
            assert seen[-1]["state"] == "succeeded" and seen[-1]["attempt"] == 2, service.log_tail()
            assert all(j["progress"]["stale"] is False for j in seen if j["attempt"] == 2)
            report("stale-after-sigkill", stale_seen_after_kill_s=round(stale_after_kill_s, 2),
                   lease_s=12, stale_limit_s=2 * 0.2 + 5.0)
    finally:
        service.stop()


def test_the_celery_worker_finishes_its_job_on_sigterm_and_exits(tmp_path):
    if not redis_answers():
        pytest.skip(f"Redis does not answer at {REDIS_URL}")
    env = {"RUNOUT_BROKER_URL": REDIS_URL, "RUNOUT_QUEUE_NAME": f"runout-test-{uuid.uuid4().hex[:10]}"}
    service = ServiceProcesses(tmp_path / ".runout", env, serve_args=["--no-worker"], worker=True).start()
    try:
        worker = service.processes["worker"]
        with service.client() as client:
            job = client.submit(medium_request(end_time_s=6.0))
            running_mid_collapse(service, job["id"], timeout_s=180)
            tree = descendants(worker.pid)
            assert tree, "the Celery worker has no pool process"
            started = time.monotonic()
            worker.send_signal(signal.SIGTERM)  # warm shutdown: finish the running task, take no other
            rc = worker.wait(300)
            took = time.monotonic() - started
            del service.processes["worker"]
            wait_until(lambda: not survivors(tree), 30, 0.1, what="the pool processes to exit")
            done = client.get(job["id"])
            assert rc == 0, service.log_tail()
            assert done["state"] == "succeeded" and done["attempt"] == 1, (done, service.log_tail())
            assert "leaked semaphore" not in service.log.read_text(errors="replace")
            report("celery-warm-shutdown", exit_status=rc, shutdown_s=round(took, 2), job_state=done["state"],
                   attempt=done["attempt"])
    finally:
        service.stop()
