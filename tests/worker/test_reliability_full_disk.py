"""A full results disk through `runout serve` as a real process (issue 32, item 7), on a
small tmpfs mounted as the artifacts' folder (skipped where mounting is not allowed):

- a job that meets ENOSPC fails cleanly and its worker process is replaced before the next
  job (HDF5's state in a process that failed a write is not trusted: the next job in the
  same process died of SIGSEGV);
- below RUNOUT_MIN_FREE_DISK_BYTES the worker leaves a queued job queued (the API refuses
  new ones: tests/service/test_reliability_disk.py); once space is freed, it runs.
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import time

import pytest
from service_support import ServiceProcesses, lease_pid, tiny_request, wait_until, watch

pytestmark = pytest.mark.slow


@contextlib.contextmanager
def tmpfs(folder, size: str):
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def heavy_request() -> dict:
    body = tiny_request(end_time_s=0.3, count=60)
    body["run"].update({"stop_at_rest": False, "output_interval_s": 0.01, "trajectory_interval_s": 0.01})
    body["outputs"] = ["runout", "profiles", "fields", "peaks", "particles"]
    return body


def test_a_job_that_fills_the_disk_fails_and_its_process_is_replaced(tmp_path):
    with tmpfs(tmp_path / "artifacts", "384k") as artifacts:
        service = ServiceProcesses(tmp_path / ".runout", {"RUNOUT_ARTIFACTS_DIR": str(artifacts),
                                                          "RUNOUT_MIN_FREE_DISK_BYTES": "0",
                                                          "RUNOUT_SETTLED_CACHE_DIR": "off"}).start()
        try:
            with service.client() as client:
                full = watch(client, client.submit(heavy_request())["id"])
                assert full[-1]["state"] == "failed", service.log_tail()
                assert "No space left" in full[-1]["error"]["detail"], full[-1]["error"]
                small = tiny_request()
                small["outputs"] = ["runout"]
                after = watch(client, client.submit(small)["id"])
                assert after[-1]["state"] == "succeeded", (after[-1].get("error"), service.log_tail())
            log = service.log.read_text()
            assert "will be replaced after its job" in log and "exited (0); replacing it" in log, service.log_tail()
            ready = re.findall(r"local worker (\S+) ready", log)
            assert len(ready) == 2 and len({lease_pid(w) for w in ready}) == 2, ready  # one worker, replaced once
        finally:
            service.stop()


def test_below_the_floor_a_queued_job_waits_and_runs_once_space_is_freed(tmp_path):
    with tmpfs(tmp_path / "artifacts", "8m") as artifacts:
        ballast = artifacts / "ballast"
        service = ServiceProcesses(tmp_path / ".runout", {"RUNOUT_ARTIFACTS_DIR": str(artifacts),
                                                          "RUNOUT_MIN_FREE_DISK_BYTES": str(4 * 2**20),
                                                          "RUNOUT_SETTLED_CACHE_DIR": "off"}).start()
        try:
            ballast.write_bytes(b"\0" * (6 * 2**20))  # 2 MiB left, below the 4 MiB floor
            store = service.store()
            job, _ = store.create_job("local", tiny_request())  # accepted before the disk filled up
            time.sleep(3.0)  # 15 of the worker's polls
            waiting = store.get_job(job.id)
            assert waiting.state == "queued" and waiting.attempt == 0, waiting.state
            ballast.unlink()
            wait_until(lambda: store.get_job(job.id).state in ("succeeded", "failed"), 120, 0.2,
                       what="the job once space is freed")
            assert store.get_job(job.id).state == "succeeded", service.log_tail()
            store.close()
        finally:
            service.stop()
