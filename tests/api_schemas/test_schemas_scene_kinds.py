"""scene.kind (issue 27): a body without one is the column collapse as before; each bench-test
kind checks its geometry against its grains and names the field it refuses."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import pytest

from api_schemas.request import SimulationRequest
from api_schemas.scene import Scene
from api_schemas.scene_kinds import CylinderLiftScene, HopperDischargeScene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_kind_request  # noqa: E402


def test_a_body_without_a_kind_is_the_column_and_dumps_as_before(body):
    request = SimulationRequest.model_validate(body)
    assert isinstance(request.scene, Scene) and request.scene_kind == "column_collapse" and request.is_column
    assert "kind" not in request.as_json()["scene"]
    named = copy.deepcopy(body)
    named["scene"]["kind"] = "column_collapse"
    assert SimulationRequest.model_validate(named).scene.channel == request.scene.channel


@pytest.mark.parametrize("kind, model", [("cylinder_lift", CylinderLiftScene), ("hopper_discharge", HopperDischargeScene)])
def test_a_kind_validates_to_its_model_with_no_column_outputs(kind, model):
    request = SimulationRequest.model_validate(tiny_kind_request(kind))
    assert isinstance(request.scene, model) and request.outputs == []
    assert SimulationRequest.model_validate(request.as_json()) == request


def test_an_unknown_kind_names_scene_kind(error_locs):
    body = tiny_kind_request("hopper_discharge")
    body["scene"]["kind"] = "vibrating_feeder"
    errors = error_locs(SimulationRequest, body)
    assert ("scene",) in errors
    assert "scene.kind must be one of" in errors[("scene",)]["msg"]


def test_a_kind_refuses_the_other_kinds_fields(error_locs):
    body = tiny_kind_request("hopper_discharge")
    body["scene"]["channel"] = {"length_m": 1, "width_m": 0.1, "height_m": 0.2, "reservoir_length_m": 0.1}
    assert ("scene", "channel") in error_locs(SimulationRequest, body)


@pytest.mark.parametrize("change, loc, words", [
    ({"outlet_diameter_m": 0.07}, ("hopper", "outlet_diameter_m"), "must be below scene.hopper.diameter_m"),
    ({"outlet_diameter_m": 0.01}, ("hopper", "outlet_diameter_m"), "at least 4 largest particle diameters"),
    ({"shape": "conical"}, ("hopper", "cone_half_angle_deg"), 'required with shape "conical"'),
    ({"cone_half_angle_deg": 30}, ("hopper", "cone_half_angle_deg"), "applies to it only"),
    ({"height_m": 0.01}, ("particles", "count"), "above the silo's top"),
])
def test_a_silo_that_cannot_hold_or_pass_its_grains_is_refused(change, loc, words, error_locs):
    body = tiny_kind_request("hopper_discharge", count=200)
    body["scene"]["hopper"].update(change)
    errors = error_locs(HopperDischargeScene, body["scene"])
    assert loc in errors and words in errors[loc]["msg"]


def test_a_tube_narrower_than_its_grains_and_a_floor_inside_it_are_refused(error_locs):
    body = tiny_kind_request("cylinder_lift")
    body["scene"]["cylinder"].update(radius_m=0.01, floor_radius_m=0.005)
    errors = error_locs(CylinderLiftScene, body["scene"])
    assert "at least 4 largest particle diameters" in errors[("cylinder", "radius_m")]["msg"]
    assert "above the tube's radius" in errors[("cylinder", "floor_radius_m")]["msg"]


@pytest.mark.parametrize("output", ["runout", "profiles", "fields", "peaks"])
def test_column_outputs_are_refused_for_a_kind_but_particles(error_locs, output):
    body = tiny_kind_request("cylinder_lift")
    body["outputs"] = ["particles", output]
    errors = error_locs(SimulationRequest, body)
    assert ("outputs", 0) not in errors and ("outputs", 1) in errors
    assert f'only "particles" (its frames and ParaView files) is written for it, "{output}" not yet' \
        in errors[("outputs", 1)]["msg"]
    body["outputs"] = []
    assert SimulationRequest.model_validate(body).outputs == []


def test_a_kind_stores_its_frames_with_particles_at_the_trajectory_interval():
    body = tiny_kind_request("rotating_drum")
    body["outputs"] = ["particles"]
    assert SimulationRequest.model_validate(body).trajectory_interval_s() == body["run"]["output_interval_s"]
    body["run"]["trajectory_interval_s"] = 0.05
    assert SimulationRequest.model_validate(body).trajectory_interval_s() == 0.05


def test_a_kind_takes_seeds_and_a_companion_run():
    body = tiny_kind_request("cylinder_lift")
    body["run"].update(seeds=[2, 3], companion_run=True)
    request = SimulationRequest.model_validate(body)  # tests/runout/test_kind_accuracy.py runs them
    assert request.run.all_seeds == [1, 2, 3] and request.run.companion_run


def test_studies_and_sweeps_take_every_kind():
    from api_schemas.study import StudyRequest
    from api_schemas.sweep import SweepRequest

    study = StudyRequest.model_validate(tiny_kind_request("hopper_discharge"))  # tests/study/test_study_kinds.py
    assert study.scene_kind == "hopper_discharge"
    sweep = SweepRequest.model_validate({"scene": tiny_kind_request("hopper_discharge"), "parameters": [
        {"path": "scene.contact.tangential.friction", "values": [0.3, 0.5]}]})  # tests/sweep/test_sweep_kinds.py
    assert sweep.scene.scene_kind == "hopper_discharge"


def test_the_conical_silo_holds_its_cone_first():
    def fill_height(count):
        body = tiny_kind_request("hopper_discharge", count=count)
        body["scene"]["hopper"].update(shape="conical", cone_half_angle_deg=30.0)
        scene = HopperDischargeScene.model_validate(body["scene"])
        assert scene.cone_height_m() == pytest.approx(0.015 * math.sqrt(3.0))  # (R - r_out) / tan 30 deg
        return scene.estimated_column_height_m(), scene.cone_height_m()

    low, cone = fill_height(200)
    assert 0.0 < low < cone  # the cone's volume first
    high, cone = fill_height(1000)
    assert cone < high < cone + 0.15
