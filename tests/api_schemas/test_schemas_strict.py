"""Strict values (issue 10): no bool-to-int, no string-to-number, finite numbers only;
integers stay valid floats and Python callers may still pass tuples for arrays."""

from __future__ import annotations

import json

import pytest

from api_schemas import SimulationRequest, StudyRequest, get_preset

COUNT = ("scene", "particles", "count")
RADIUS = ("scene", "particles", "psd", "radius_m")


def _set(data: dict, path: tuple, value) -> dict:
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, error_type", [
    (COUNT, True, "int_type"),
    (COUNT, "500", "int_type"),
    (COUNT, 500.5, "int_type"),
    (RADIUS, "0.01", "float_type"),
    (RADIUS, True, "float_type"),
    (("run", "seed"), False, "int_type"),
    (("run", "end_time_s"), "2.5", "float_type"),
    (("run", "companion_run"), "true", "bool_type"),
    (("run", "companion_run"), 1, "bool_type"),
    (("run", "seeds"), ["2"], "int_type"),
    (("scene", "contact", "normal", "stiffness_n_m"), "2e4", "float_type"),
], ids=lambda v: repr(v))
def test_no_coercion_from_json(body, error_locs, path, value, error_type):
    loc = path + (0,) if isinstance(value, list) else path
    errors = error_locs(SimulationRequest, _set(body, path, value))
    assert errors[loc]["type"] == error_type


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
@pytest.mark.parametrize("path", [("run", "end_time_s"), RADIUS, ("scene", "gravity_m_s2")])
def test_non_finite_numbers_are_refused_as_such(body, error_locs, token, path):
    text = json.dumps(_set(body, path, "TOKEN")).replace('"TOKEN"', token)
    errors = error_locs(SimulationRequest, json.loads(text))
    assert errors[path]["type"] == "finite_number" and "finite" in errors[path]["msg"]


def test_integers_are_floats_in_json_and_in_python(body):
    body["run"]["end_time_s"] = 1
    body["scene"]["material"]["density_kg_m3"] = 2000
    body["scene"]["particles"]["psd"]["radius_m"] = 1e-2
    request = SimulationRequest.model_validate_json(json.dumps(body))
    assert request.run.end_time_s == 1.0 and isinstance(request.run.end_time_s, float)
    assert SimulationRequest.model_validate(body) == request


def test_python_callers_may_pass_tuples_for_arrays(body):
    body["outputs"] = ("runout", "peaks")
    body["run"]["seeds"] = (2, 3)
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": (5e-3, 1.5e-2),
                                         "cumulative_fraction": (0, 1), "basis": "number"}
    request = SimulationRequest.model_validate(body)
    assert request.outputs == ["runout", "peaks"] and request.run.seeds == [2, 3]
    assert request.scene.particles.psd.cumulative_fraction == [0.0, 1.0]
    study = StudyRequest.model_validate({**body, "levels_dt_fraction_of_tc": (0.05, 0.02), "run": {
        **body["run"], "seeds": ()}})
    assert study.levels_dt_fraction_of_tc == [0.05, 0.02]


def test_presets_round_trip_through_json():
    for name in ("paper-mono-a1.1", "paper-poly-a1.1"):
        preset = get_preset(name)
        assert SimulationRequest.model_validate_json(json.dumps(preset.as_json())) == preset
        assert SimulationRequest.model_validate(preset.as_json()) == preset
