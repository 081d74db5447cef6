"""Shared helpers of the service, worker and client tests: tiny scenes, a live HTTP
server (real uvicorn on a free port), service subprocesses, PostgreSQL schemas."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
PG_URL = os.environ.get("RUNOUT_TEST_PG_URL", "postgresql://127.0.0.1:5432/test")
REDIS_URL = os.environ.get("RUNOUT_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")


def tiny_request(end_time_s: float = 0.1, count: int = 30, seed: int = 1) -> dict:
    """A scene that runs in about a second once the kernels are compiled."""
    return {
        "scene": {
            "channel": {"length_m": 0.3, "width_m": 0.04, "height_m": 0.12, "reservoir_length_m": 0.05},
            "material": {"density_kg_m3": 2000},
            "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.005}, "count": count},
            "contact": {"normal": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.2},
                        "tangential": {"stiffness_n_m": 2e2, "damping_n_s_m": 0.02, "friction": 0.5}},
            "gravity_m_s2": 9.81,
        },
        "run": {"end_time_s": end_time_s, "output_interval_s": 0.02, "seed": seed,
                "settling": {"min_time_s": 0.05, "max_time_s": 0.2}},
        "outputs": ["runout", "profiles", "fields", "peaks"],
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(predicate, timeout_s: float = 60.0, interval_s: float = 0.1, what: str = "condition"):
    """Poll `predicate` until it returns something truthy; that value."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(interval_s)


def postgres_answers() -> bool:
    try:
        import psycopg

        with psycopg.connect(PG_URL, connect_timeout=2):
            return True
    except Exception:
        return False


def redis_answers() -> bool:
    try:
        import redis

        return bool(redis.Redis.from_url(REDIS_URL, socket_timeout=2).ping())
    except Exception:
        return False


@contextlib.contextmanager
def postgres_schema():
    """A fresh schema name, dropped afterwards."""
    import psycopg

    schema = f"runout_test_{uuid.uuid4().hex[:12]}"
    try:
        yield schema
    finally:
        with psycopg.connect(PG_URL, autocommit=True) as conn:
            conn.execute(f"DROP SCHEMA IF EXISTS {schema} CASCADE")


class LiveServer:
    """The app of `create_app(settings)` served by real uvicorn in a thread, over HTTP."""

    def __init__(self, settings):
        import uvicorn

        from service.app import create_app

        self.app = create_app(settings)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning",
                                lifespan="on")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> "LiveServer":
        self.thread.start()
        wait_until(lambda: self.server.started, 30, what="uvicorn start")
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(10)

    def client(self, key: str | None = None, **kwargs) -> httpx.Client:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30, **kwargs)


def service_env(data_dir: Path, **overrides: str) -> dict:
    """Environment of a service subprocess: everything under data_dir, quick leases."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RUNOUT_")}
    env.update({
        "RUNOUT_DATA_DIR": str(data_dir),
        "RUNOUT_LEASE_S": "3",
        "RUNOUT_RECONCILE_INTERVAL_S": "0.5",
        "RUNOUT_POLL_INTERVAL_S": "0.2",
        "RUNOUT_PROGRESS_INTERVAL_S": "0.2",
        "PYTHONUNBUFFERED": "1",
    })
    env.update(overrides)
    return env


def start_cli(args: list[str], env: dict, log_path: Path) -> subprocess.Popen:
    """`python -m runout.cli ARGS` in its own process group, output to log_path."""
    log = open(log_path, "ab")
    return subprocess.Popen([sys.executable, "-m", "runout.cli", *args], cwd=REPO, env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def stop_process(process: subprocess.Popen, timeout_s: float = 15.0) -> None:
    """SIGTERM the process group we started, SIGKILL it if it lingers."""
    import signal

    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait(5)
    # stray children (pool processes) of that group
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(process.pid, signal.SIGKILL)


def http_ready(url: str) -> bool:
    try:
        return httpx.get(f"{url}/healthz", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False


def lease_pid(lease_owner: str) -> int:
    """The pid inside a worker id `host:pid:nonce`."""
    return int(lease_owner.split(":")[1])
