"""Fixtures of the service tests: both job-store backends, settings in a temp dir, and a
client of tenants team-a and team-b on the module's own `server` fixture (a LiveServer)."""

from __future__ import annotations

import pytest
from service_support import backend_store

from service import auth
from service.settings import Settings


@pytest.fixture(params=["sqlite", "postgres"])
def store(request, tmp_path):
    """Each JobStore test runs on SQLite (WAL) and on a fresh PostgreSQL schema."""
    with backend_store(request.param, tmp_path) as s:
        yield s


@pytest.fixture
def settings(tmp_path):
    return Settings(data_dir=tmp_path / ".runout")


@pytest.fixture
def a(server):
    with server.client(auth.issue_key(server.app.state.store, "team-a")) as client:
        yield client


@pytest.fixture
def b(server):
    with server.client(auth.issue_key(server.app.state.store, "team-b")) as client:
        yield client
