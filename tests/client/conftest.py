"""Client tests share the service tests' helpers (tests/service/service_support.py)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))


@pytest.fixture
def client(server):
    """A RunoutClient of tenant team-a on the module's `server` (a LiveServer)."""
    from runout.client import RunoutClient
    from service import auth

    with RunoutClient(server.url, auth.issue_key(server.app.state.store, "team-a")) as c:
        yield c
