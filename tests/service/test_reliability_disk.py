"""A full results disk refuses new work (issue 32, item 7): `/readyz` reports the free space
and is not ready below RUNOUT_MIN_FREE_DISK_BYTES, and submissions are 507 with Retry-After,
nothing stored. The floor is set above the real free space to make the disk 'full'."""

from __future__ import annotations

import pytest
from service_support import LiveServer, assert_problem, tiny_request

from service import auth, disk
from service.settings import Settings

POSTS = {"/v1/simulations": tiny_request(),
         "/v1/studies": {**tiny_request(), "levels_dt_fraction_of_tc": [0.05, 0.02]}}


@pytest.fixture
def data_dir(tmp_path):
    return tmp_path / ".runout"


def test_readiness_reports_the_free_space(data_dir):
    with LiveServer(Settings(data_dir=data_dir)) as server, server.client() as anonymous:
        ready = anonymous.get("/readyz").json()
    assert ready["status"] == "ready" and ready["checks"]["disk"] == "ok"
    assert ready["disk"]["free_bytes"] > ready["disk"]["min_free_bytes"] > 0


@pytest.mark.parametrize("path", sorted(POSTS))
def test_below_the_floor_readiness_fails_and_submissions_are_507(data_dir, path):
    floor = disk.free_bytes(data_dir) + 2**40
    with LiveServer(Settings(data_dir=data_dir, min_free_disk_bytes=floor)) as server:
        key = auth.issue_key(server.app.state.store, "team-d")
        with server.client() as anonymous:
            body = assert_problem(anonymous.get("/readyz"), 503)
        assert body["checks"]["disk"].startswith("low") and body["disk"]["min_free_bytes"] == floor
        with server.client(key) as client:
            refused = client.post(path, json=POSTS[path])
            problem = assert_problem(refused, 507)
            assert problem["type"] == "urn:runout:problem:insufficient-storage"
            assert refused.headers["retry-after"] and problem["free_bytes"] < floor
            assert client.get(path).status_code == 200  # reading goes on
        assert server.app.state.store.list_jobs("team-d", limit=10) == []


def test_a_floor_of_zero_is_not_checked(data_dir):
    assert disk.below_floor(data_dir, 0) is None
    assert disk.below_floor(data_dir, disk.free_bytes(data_dir) + 2**40) is not None
