"""One answer for any thread count (issue 29 §1) on every scene kind: the threaded kernel on
two threads steps each bench test and an equipment scene (a pour, moving and removed walls,
walls of their own material) bit for bit as the serial kernel, and every observable of the
kind's block is the same number."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from api_schemas.request import SimulationRequest
from engine.scenes.base import run_scene
from runout.plan import own_wall_laws, plan
from runout.scene_pipeline import grains_of, protocol_of, scene_for

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_equipment_request, tiny_kind_request  # noqa: E402


def pouring_equipment() -> dict:
    body = tiny_equipment_request(end_time_s=0.3, count=80)
    scene = body["scene"]
    del scene["fill"]
    scene["pour"] = {"centre_m": [0.0, 0.0, 0.12], "radius_m": 0.025, "mass_rate_kg_s": 0.05}
    scene["walls"][2]["remove_at_s"] = 0.15
    scene["walls"][3]["motion"] = {"velocity_m_s": [0.0, 0.05, 0.0]}
    law = scene["contact"]
    scene["walls"][0]["contact"] = {"normal": law["normal"], "tangential": {**law["tangential"], "friction": 0.2}}
    return body


CASES = {"cylinder_lift": lambda: tiny_kind_request("cylinder_lift", end_time_s=0.3),
         "hopper_discharge": lambda: tiny_kind_request("hopper_discharge", end_time_s=0.3),
         "rotating_drum": lambda: tiny_kind_request("rotating_drum", end_time_s=0.3),
         "equipment": pouring_equipment}


def run(body: dict, threaded: bool):
    request = SimulationRequest.model_validate(body)
    the_plan = plan(request)
    grains = dataclasses.replace(grains_of(request, the_plan, 1), threads=2 if threaded else 1, threaded=threaded)
    return run_scene(scene_for(request.scene, request.run.end_time_s, own_wall_laws(request)), grains,
                     protocol_of(request), 1)


@pytest.mark.parametrize("kind", list(CASES))
def test_two_threads_step_every_scene_kind_as_one_thread_bit_for_bit(kind):
    serial, threaded = run(CASES[kind](), False), run(CASES[kind](), True)
    assert threaded.sim.features.threaded and not serial.sim.features.threaded
    assert serial.sim.steps == threaded.sim.steps and serial.stop_reason == threaded.stop_reason
    for name in ("pos", "vel", "omg"):
        assert np.array_equal(getattr(serial.sim, name), getattr(threaded.sim, name)), name
    assert np.array_equal(serial.sim.mesh.impulse(), threaded.sim.mesh.impulse())
    assert serial.block == threaded.block  # every observable, the series included
