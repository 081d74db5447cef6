"""A sweep's spec: paths resolved against the request model, values against the field's own
range, the limits on points x seeds; every refusal names its field."""

from __future__ import annotations

import copy

import pytest
from pydantic import ValidationError

from api_schemas import get_preset
from api_schemas import limits as L
from api_schemas.sweep import SweepRequest, count_for_aspect_ratio

SCENE = get_preset("paper-mono-a1.1").as_json()


def refusals(parameters, scene=None, **extra) -> list[tuple[tuple, str, str]]:
    with pytest.raises(ValidationError) as info:
        SweepRequest.model_validate({"scene": scene or SCENE, "parameters": parameters, **extra})
    return [(e["loc"], e["type"], e["msg"]) for e in info.value.errors()]


def one(parameters, **extra) -> tuple[tuple, str, str]:
    found = refusals(parameters, **extra)
    assert len(found) == 1, found
    return found[0]


def test_a_valid_sweep_has_the_product_of_its_values_as_points():
    sweep = SweepRequest.model_validate({"scene": SCENE, "parameters": [
        {"path": "scene.contact.rolling.friction", "values": [0.0, 0.1]},
        {"path": "run.end_time_s", "values": [1.0, 1.5, 2.0]}], "seeds": [1, 2]})
    points = sweep.points()
    assert len(points) == 6 and points[0] == {"scene.contact.rolling.friction": 0.0, "run.end_time_s": 1.0}
    request = sweep.point_request(points[-1])
    assert request.scene.contact.rolling.friction == 0.1 and request.run.end_time_s == 2.0
    assert sweep.sweep_seeds() == [1, 2]


def test_unknown_path_names_the_missing_field():
    loc, kind, message = one([{"path": "scene.contact.rolling.fricton", "values": [0.1]}])
    assert loc == ("parameters", 0, "path") and kind == "unknown_path"
    assert "fricton" in message and "friction" in message  # says what is there


@pytest.mark.parametrize("path", ["scene.contact.rolling", "outputs", "run.settling.friction",
                                  "run.stop_at_rest", "scene.particles.psd.kind"])
def test_a_non_numeric_field_is_refused(path):
    loc, kind, message = one([{"path": path, "values": [1.0]}])
    assert loc == ("parameters", 0, "path") and kind == "not_numeric" and path in message


def test_a_field_of_an_absent_block_is_refused():
    loc, kind, message = one([{"path": "scene.contact.walls.normal.stiffness_n_m", "values": [1e4]}])
    assert kind == "absent_block" and "scene.contact.walls" in message


def test_values_outside_the_fields_own_range_are_refused_one_by_one():
    found = refusals([{"path": "scene.contact.rolling.friction", "values": [0.1, 12.0, -1.0]}])
    assert [(loc, kind) for loc, kind, _ in found] == [(("parameters", 0, "values", 1), "out_of_range"),
                                                        (("parameters", 0, "values", 2), "out_of_range")]
    assert L.FRICTION.text() in found[0][2]


def test_integer_fields_take_integers_and_values_must_be_distinct():
    found = refusals([{"path": "scene.particles.count", "values": [100, 100.5, 100]}])
    assert {(loc[-1], kind) for loc, kind, _ in found} == {(1, "out_of_range"), (2, "duplicate")}


def test_empty_values_and_duplicate_paths():
    loc, kind, _ = one([{"path": "run.end_time_s", "values": []}])
    assert loc == ("parameters", 0, "values") and kind == "too_short"
    loc, kind, _ = one([{"path": "run.end_time_s", "values": [1.0]}, {"path": "run.end_time_s", "values": [2.0]}])
    assert loc == ("parameters", 1, "path") and kind == "duplicate"


def test_a_value_the_scene_refuses_is_named_at_that_value():
    loc, kind, message = one([{"path": "run.output_interval_s", "values": [0.01, 3.0]}])
    assert loc == ("parameters", 0, "values", 1) and kind == "scene_refused" and "run.end_time_s" in message


def test_too_many_points_times_seeds_is_refused_against_the_limit():
    values = [0.1 * i for i in range(16)]
    loc, kind, message = one([{"path": "scene.contact.rolling.friction", "values": values},
                              {"path": "run.end_time_s", "values": [1.0 + 0.1 * i for i in range(8)]}],
                             seeds=[1, 2, 3])
    assert loc == ("parameters",) and kind == "too_many_runs" and "384 runs" in message
    assert str(int(L.SWEEP_RUNS.high)) in message
    assert one([{"path": "run.end_time_s", "values": [1.0]}], seeds=list(range(40)))[0] == ("seeds",)


def test_seeds_reserved_paths_and_companion_runs():
    loc, kind, _ = one([{"path": "run.seed", "values": [1]}])
    assert kind == "reserved_path"
    scene = copy.deepcopy(SCENE)
    scene["run"]["seeds"] = [2]
    assert one([{"path": "run.end_time_s", "values": [1.0]}], scene=scene)[0] == ("scene", "run", "seeds")
    assert one([{"path": "run.end_time_s", "values": [1.0]}], seeds=[1, 1])[0] == ("seeds", 1)


def test_aspect_ratio_refuses_a_count_parameter_a_bad_value_and_a_column_that_does_not_fit():
    loc, kind, _ = one([{"path": "aspect_ratio", "values": [1.0]}, {"path": "scene.particles.count", "values": [10]}])
    assert kind == "mutually_exclusive"
    assert one([{"path": "aspect_ratio", "values": [0.0]}])[1] == "out_of_range"
    loc, kind, message = one([{"path": "aspect_ratio", "values": [1.0, 3.0]}])  # the seed's channel is 0.35 m high
    assert loc == ("parameters", 0, "values", 1) and "scene.channel.height_m" in message
    assert one([{"path": "run.end_time_s", "values": [1.0]}], packing_fraction=0.5)[1] == "unused_parameter"


def test_sweeping_dt_s_replaces_the_scenes_dt_fraction():
    sweep = SweepRequest.model_validate({"scene": SCENE, "parameters": [{"path": "run.dt_s", "values": [1e-5]}]})
    run = sweep.point_request(sweep.points()[0]).run
    assert run.dt_s == 1e-5 and run.dt_fraction_of_tc is None


def test_aspect_ratio_count_estimate_is_the_bulk_below_a_top_layer(mono_sweep):
    scene = get_preset("paper-mono-a1.1").scene
    phi = L.SWEEP_PACKING_FRACTION["scene"]
    # the seed's column: 500 spheres settled (poured) to a = 1.244 on this engine
    assert count_for_aspect_ratio(scene, 1.244, phi) == pytest.approx(500, rel=0.03)
    counts = [count_for_aspect_ratio(scene, a, phi) for a in (1.0, 2.0, 3.0)]
    step = (2.0 * scene.channel.reservoir_length_m * phi * scene.channel.width_m
            * scene.channel.reservoir_length_m / scene.particles.mean_particle_volume_m3())
    assert counts[2] - counts[0] == pytest.approx(step, abs=1)  # linear in a
    sweep = mono_sweep([{"path": "aspect_ratio", "values": [1.0, 2.0]}])
    assert sweep.resolved_packing_fraction() == phi
    assert [sweep.point_request(p).scene.particles.count for p in sweep.points()] == counts[:2]
    dense = mono_sweep([{"path": "aspect_ratio", "values": [1.0]}], packing_fraction=0.6)
    assert dense.point_request({"aspect_ratio": 1.0}).scene.particles.count > counts[0]
