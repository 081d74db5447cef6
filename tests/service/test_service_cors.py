"""CORS (issue 11): off by default; with RUNOUT_CORS_ORIGINS, a browser tool on an allowed
origin may call the API, and no other origin is answered with CORS headers."""

from __future__ import annotations

from service_support import LiveServer, tiny_request

from service import auth
from service.settings import Settings

TOOL = "https://tools.example.com"
PREFLIGHT = {"Origin": TOOL, "Access-Control-Request-Method": "POST",
             "Access-Control-Request-Headers": "authorization, content-type"}


def test_no_cors_headers_by_default(tmp_path):
    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as live, live.client() as client:
        answer = client.get("/v1/presets", headers={"Origin": TOOL})
        assert "access-control-allow-origin" not in answer.headers
        assert client.options("/v1/simulations", headers=PREFLIGHT).status_code == 405


def test_an_allowed_origin_gets_preflight_and_exposed_headers(tmp_path):
    settings = Settings(data_dir=tmp_path / ".runout", cors_origins=[TOOL])
    with LiveServer(settings) as live:
        key = auth.issue_key(live.app.state.store, "t")
        with live.client() as client:
            preflight = client.options("/v1/simulations", headers=PREFLIGHT)
            assert preflight.status_code == 200
            assert preflight.headers["access-control-allow-origin"] == TOOL
            assert "POST" in preflight.headers["access-control-allow-methods"]
            posted = client.post("/v1/simulations", json=tiny_request(),
                                 headers={"Origin": TOOL, "Authorization": f"Bearer {key}"})
            assert posted.status_code == 202
            assert posted.headers["access-control-allow-origin"] == TOOL
            assert "location" in posted.headers["access-control-expose-headers"].lower()
            other = client.get("/v1/presets", headers={"Origin": "https://elsewhere.example"})
            assert "access-control-allow-origin" not in other.headers
