"""Fixtures of the service tests: both job-store backends, settings in a temp dir."""

from __future__ import annotations

import pytest
from service_support import PG_URL, postgres_answers, postgres_schema

from service.settings import Settings
from service.store_postgres import PostgresStore
from service.store_sqlite import SqliteStore


@pytest.fixture(params=["sqlite", "postgres"])
def store(request, tmp_path):
    """Each JobStore test runs on SQLite (WAL) and on a fresh PostgreSQL schema."""
    if request.param == "sqlite":
        s = SqliteStore(tmp_path / "jobs.sqlite3")
        yield s
        s.close()
        return
    if not postgres_answers():
        pytest.skip(f"PostgreSQL does not answer at {PG_URL}")
    with postgres_schema() as schema:
        s = PostgresStore(PG_URL, schema=schema)
        yield s
        s.close()


@pytest.fixture
def settings(tmp_path):
    return Settings(data_dir=tmp_path / ".runout")
