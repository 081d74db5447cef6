"""An unknown field a designer puts in the wrong place is answered with where it belongs
(issue 31): over HTTP in the problem's `errors[]`, and on the CLI's error line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from api_schemas.misplaced import HOMES, misplaced_hint


@pytest.mark.parametrize("path, expected", [
    ("scene.material.restitution", "restitution belongs in scene.contact.normal.restitution"),
    ("scene.contact.restitution", "restitution belongs in scene.contact.normal.restitution"),
    ("scene.scene.material.restitution", "restitution belongs in scene.scene.contact.normal.restitution"),
    ("scene.contact.normal.restitution_coefficient", "restitution_coefficient belongs in scene.contact.normal.restitution"),
    ("scene.material.youngs_modulus", "youngs_modulus belongs in scene.contact.hertz_mindlin.young_modulus_pa (in Pa"),
    ("scene.contact.hertz_mindlin.poissons_ratio", "poissons_ratio belongs in scene.contact.hertz_mindlin.poisson_ratio"),
    ("scene.contact.friction_coefficient", "friction_coefficient belongs in scene.contact.tangential.friction"),
    ("scene.contact.tangential.mu_s", "mu_s belongs in scene.contact.tangential.friction"),
    ("scene.particles.radius_m", "radius_m belongs in scene.particles.psd.radius_m"),
    ("scene.material.youngs_modulus_pa", "youngs_modulus_pa belongs in scene.contact.hertz_mindlin.young_modulus_pa"),
])
def test_the_hint_names_the_path_that_takes_the_field(path, expected):
    assert misplaced_hint(path).startswith(expected)


def test_no_hint_for_other_names_or_a_field_already_at_home():
    assert misplaced_hint("scene.material.colour") is None
    # a home that exists takes its field: validating a request there raises no extra_forbidden
    for name, (home, _) in HOMES.items():
        if home is not None:
            assert misplaced_hint(home) is None, name


def test_the_service_problem_carries_the_hint(tmp_path):
    from service_support import LiveServer, assert_problem, tiny_request

    from service import auth
    from service.settings import Settings

    body = tiny_request()
    body["scene"]["material"]["restitution"] = 0.5
    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as server:
        with server.client(auth.issue_key(server.app.state.store, "team-h")) as client:
            problem = assert_problem(client.post("/v1/simulations", json=body), 422)
    [error] = problem["errors"]
    assert error["field"] == "scene.material.restitution" and error["type"] == "extra_forbidden"
    assert error["hint"].startswith("restitution belongs in scene.contact.normal.restitution")
    assert "scene.contact.normal.restitution" in error["message"]


def test_the_cli_error_line_carries_the_hint(tmp_path):
    from api_schemas import get_preset

    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["material"]["restitution"] = 0.5
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(body))
    done = subprocess.run([sys.executable, "-m", "runout.interfaces.cli", "run", str(scene), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "scene.material.restitution: Extra inputs are not permitted: restitution belongs in " \
           "scene.contact.normal.restitution" in done.stderr
