"""Redis crashes with a job waiting in the queue: with append-only persistence (the
compose file's `--appendonly yes`) the message survives, and a worker started after the
restart runs the job. Uses a private redis-server on a free port, never the shared one."""

from __future__ import annotations

import shutil
import signal
import subprocess
import uuid

import pytest
from service_support import ServiceProcesses, free_port, tiny_request, wait_until, watch

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("redis-server") is None, reason="no redis-server binary")]


def start_redis(port: int, folder) -> subprocess.Popen:
    process = subprocess.Popen(
        ["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--dir", str(folder), "--save", "",
         "--appendonly", "yes", "--appendfsync", "always"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import redis

    wait_until(lambda: _pings(redis.Redis(port=port, socket_timeout=0.5)), 20, 0.1, what="private redis")
    return process


def _pings(client) -> bool:
    try:
        return bool(client.ping())
    except Exception:
        return False


def test_a_queued_job_survives_a_redis_crash(tmp_path):
    port = free_port()
    folder = tmp_path / "redis"
    folder.mkdir()
    redis_process = start_redis(port, folder)
    env = {"RUNOUT_BROKER_URL": f"redis://127.0.0.1:{port}/0",
           "RUNOUT_QUEUE_NAME": f"runout-restart-{uuid.uuid4().hex[:8]}"}
    service = ServiceProcesses(tmp_path / ".runout", env, serve_args=["--no-worker"]).start()
    try:
        with service.client() as client:
            job = client.submit(tiny_request(seed=21))  # acknowledged (202) with no worker running
            redis_process.send_signal(signal.SIGKILL)  # crash, no shutdown save
            redis_process.wait(10)
            redis_process = start_redis(port, folder)
            service.start_worker()
            final = watch(client, job["id"], timeout_s=180)[-1]
        assert final["state"] == "succeeded", service.log_tail()
        assert final["attempt"] == 1
    finally:
        service.stop()
        redis_process.kill()
        redis_process.wait(10)
