"""Fixtures of the service tests: both job-store backends, settings in a temp dir."""

from __future__ import annotations

import pytest
from service_support import backend_store

from service.settings import Settings


@pytest.fixture(params=["sqlite", "postgres"])
def store(request, tmp_path):
    """Each JobStore test runs on SQLite (WAL) and on a fresh PostgreSQL schema."""
    with backend_store(request.param, tmp_path) as s:
        yield s


@pytest.fixture
def settings(tmp_path):
    return Settings(data_dir=tmp_path / ".runout")
