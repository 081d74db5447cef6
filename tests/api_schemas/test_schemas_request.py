"""SimulationRequest: the issue-4 body, strictness at every level, ranges, cross-field checks."""

from __future__ import annotations

import copy
import math

import pytest
from pydantic import ValidationError

from api_schemas import SimulationRequest
from api_schemas.limits import DEFAULT_DT_FRACTION_OF_TC


def _full_body(body: dict, psd: dict | None = None) -> dict:
    """The issue-4 body with every optional block present, so every level exists."""
    data = copy.deepcopy(body)
    if psd is not None:
        data["scene"]["particles"]["psd"] = psd
    law = data["scene"]["contact"]
    data["scene"]["contact"]["walls"] = {k: copy.deepcopy(law[k]) for k in ("normal", "tangential", "rolling", "torsion")}
    data["run"]["settling"] = {"kinetic_energy_ratio": 1e-4, "min_time_s": 0.2, "max_time_s": 5.0}
    data["run"]["trajectory_interval_s"] = 0.1
    data["run"]["seeds"] = [2, 3]
    data["outputs"] = ["runout", "profiles", "fields", "peaks", "particles"]
    data["observables"] = {"runout": {"mass_fraction": 0.95},
                           "fields": {"spacing_m": 0.01, "kernel_width_m": 0.01, "cutoff_multiple": 3},
                           "profiles": {"bin_width_m": 0.02}}
    return data


def _object_paths(node, path=()):
    if isinstance(node, dict):
        yield path
        for key, value in node.items():
            yield from _object_paths(value, path + (key,))


def _at(data: dict, path: tuple) -> dict:
    for key in path:
        data = data[key]
    return data


TABLE = {"kind": "table", "radius_m": [0.005, 0.01, 0.015], "cumulative_fraction": [0.0, 0.4, 1.0], "basis": "mass"}


def test_issue_4_example_parses(body):
    request = SimulationRequest.model_validate(body)
    assert request.scene.channel.reservoir_length_m == 0.15
    assert request.scene.particles.count == 500
    assert request.scene.particles.psd.radius_m == 0.01
    assert request.scene.contact.rolling.friction == 0.05
    assert request.scene.contact.walls is None  # walls use the particle law
    assert request.run.dt_fraction_of_tc == 0.02 and request.run.dt_s is None
    assert request.outputs == ["runout", "profiles", "fields", "peaks"]
    assert request.run.settling.kinetic_energy_ratio == 1e-4
    assert (request.run.settling.min_time_s, request.run.settling.max_time_s) == (0.2, 10.0)
    assert request.run.companion_run is False and request.run.seeds == []
    assert request.observables.runout.mass_fraction == 0.95


def test_full_body_parses(body):
    for psd in (None, TABLE):
        SimulationRequest.model_validate(_full_body(body, psd))


@pytest.mark.parametrize("psd", [None, TABLE], ids=["monodisperse", "table"])
def test_unknown_field_refused_at_every_level(body, error_locs, psd):
    full = _full_body(body, psd)
    paths = list(_object_paths(full))
    assert len(paths) >= 15  # every block of the request is visited
    for path in paths:
        data = copy.deepcopy(full)
        _at(data, path)["colour"] = "red"
        errors = error_locs(SimulationRequest, data)
        assert list(errors) == [path + ("colour",)], path
        assert errors[path + ("colour",)]["type"] == "extra_forbidden"


def test_friction_modes_omitted_or_null_are_off(body):
    del body["scene"]["contact"]["rolling"]
    body["scene"]["contact"]["torsion"] = None
    contact = SimulationRequest.model_validate(body).scene.contact
    assert contact.rolling is None and contact.torsion is None and contact.tangential is not None


def test_walls_override_has_the_particle_shape_without_nesting(body, error_locs):
    body["scene"]["contact"]["walls"] = {"normal": {"stiffness_n_m": 1e5, "damping_n_s_m": 1.0}}
    walls = SimulationRequest.model_validate(body).scene.contact.walls
    assert walls.normal.stiffness_n_m == 1e5 and walls.tangential is None
    body["scene"]["contact"]["walls"]["walls"] = None
    assert ("scene", "contact", "walls", "walls") in error_locs(SimulationRequest, body)


@pytest.mark.parametrize("path, value", [
    (("scene", "particles", "psd", "radius_m"), -0.01),
    (("scene", "particles", "psd", "radius_m"), 0.6),
    (("scene", "particles", "count"), 0),
    (("scene", "particles", "count"), 2_000_001),
    (("scene", "material", "density_kg_m3"), 0.5),
    (("scene", "contact", "normal", "stiffness_n_m"), 0.0),
    (("scene", "contact", "normal", "damping_n_s_m"), -1.0),
    (("scene", "contact", "tangential", "friction"), 11.0),
    (("scene", "gravity_m_s2"), 0.0),
    (("scene", "channel", "width_m"), 0.0),
    (("run", "end_time_s"), 101.0),
    (("run", "dt_fraction_of_tc"), 0.0),
    (("run", "dt_fraction_of_tc"), 1.5),
    (("run", "seed"), -1),
    (("run", "output_interval_s"), 0.0),
])
def test_out_of_range_refused_with_its_loc(body, error_locs, path, value):
    _at(body, path[:-1])[path[-1]] = value
    errors = error_locs(SimulationRequest, body)
    assert list(errors) == [path]
    assert errors[path]["type"] in {"greater_than", "greater_than_equal", "less_than_equal"}


def test_bad_psd_kind_is_refused_at_psd(body, error_locs):
    body["scene"]["particles"]["psd"] = {"kind": "gaussian", "radius_m": 0.01}  # lognormal is one since issue 26
    assert error_locs(SimulationRequest, body)[("scene", "particles", "psd")]["type"] == "union_tag_invalid"


# --- PSD table -------------------------------------------------------------------------

@pytest.mark.parametrize("radii, fractions, loc", [
    ([0.005, 0.01, 0.015], [0.0, 0.6, 0.5, 1.0], ("cumulative_fraction",)),  # lengths differ
    ([0.005, 0.01, 0.015], [0.0, 0.6, 0.5], ("cumulative_fraction", 2)),  # last is not 1
    ([0.005, 0.01, 0.015, 0.02], [0.0, 0.6, 0.5, 1.0], ("cumulative_fraction", 2)),  # decreasing
    ([0.005, 0.01, 0.015], [1.0, 1.0, 1.0], ("cumulative_fraction", 0)),  # all below the finest sieve
    ([0.005, 0.005, 0.015], [0.0, 0.5, 1.0], ("radius_m", 1)),  # not strictly increasing
    ([0.01, 0.005, 0.015], [0.0, 0.5, 1.0], ("radius_m", 1)),
    ([0.005, 0.01], [0.0, 1.2], ("cumulative_fraction", 1)),  # outside [0, 1]
])
def test_bad_psd_table_refused_naming_the_entry(body, error_locs, radii, fractions, loc):
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": radii,
                                         "cumulative_fraction": fractions, "basis": "number"}
    errors = error_locs(SimulationRequest, body)
    full_loc = ("scene", "particles", "psd") + loc
    assert full_loc in errors
    if errors[full_loc]["type"] == "psd_table":
        assert f"scene.particles.psd.{loc[0]}" in errors[full_loc]["msg"]


def test_non_monotone_fractions_refused(body, error_locs):
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": [0.005, 0.01, 0.015, 0.02],
                                         "cumulative_fraction": [0.0, 0.7, 0.3, 1.0], "basis": "mass"}
    errors = error_locs(SimulationRequest, body)
    error = errors[("scene", "particles", "psd", "cumulative_fraction", 2)]
    assert list(errors) == [("scene", "particles", "psd", "cumulative_fraction", 2)]
    assert error["type"] == "psd_table" and "non-decreasing" in error["msg"]


def test_single_point_table_refused(body, error_locs):
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": [0.01], "cumulative_fraction": [1.0],
                                         "basis": "number"}
    errors = error_locs(SimulationRequest, body)
    assert errors[("scene", "particles", "psd", "radius_m")]["type"] == "too_short"


# --- count or total mass ---------------------------------------------------------------

def test_count_and_total_mass_are_exclusive(body, error_locs):
    body["scene"]["particles"]["total_mass_kg"] = 4.0
    error = error_locs(SimulationRequest, body)[("scene", "particles", "total_mass_kg")]
    assert error["type"] == "mutually_exclusive" and "scene.particles.count" in error["msg"]
    del body["scene"]["particles"]["count"], body["scene"]["particles"]["total_mass_kg"]
    error = error_locs(SimulationRequest, body)[("scene", "particles", "count")]
    assert error["type"] == "missing_one_of"


def test_total_mass_gives_the_count(body):
    del body["scene"]["particles"]["count"]
    mass_one_kg = 2000 * 4 / 3 * math.pi * 0.01**3  # one 1 cm sphere, by hand
    body["scene"]["particles"]["total_mass_kg"] = 500 * mass_one_kg
    particles = SimulationRequest.model_validate(body).scene.particles
    assert particles.expected_count(2000.0) == pytest.approx(500.0, rel=1e-12)


def test_total_mass_implying_too_many_particles_refused(body, error_locs):
    del body["scene"]["particles"]["count"]
    body["scene"]["particles"]["psd"]["radius_m"] = 1e-4  # 8.4e-9 kg each: 1 kg is 1.2e8 grains
    body["scene"]["particles"]["total_mass_kg"] = 1.0
    error = error_locs(SimulationRequest, body)[("scene", "particles", "total_mass_kg")]
    assert error["type"] == "particle_count" and "[1, 2e+06]" in error["msg"]


# --- geometry --------------------------------------------------------------------------

def test_gate_must_be_inside_the_channel(body, error_locs):
    body["scene"]["channel"]["reservoir_length_m"] = 2.15
    error = error_locs(SimulationRequest, body)[("scene", "channel", "reservoir_length_m")]
    assert error["type"] == "geometry" and "scene.channel.length_m" in error["msg"]


def test_grains_wider_than_the_channel_refused(body, error_locs):
    body["scene"]["particles"]["psd"]["radius_m"] = 0.08  # diameter 0.16 m > width 0.15 m
    body["scene"]["particles"]["count"] = 1
    error = error_locs(SimulationRequest, body)[("scene", "particles", "psd", "radius_m")]
    assert "scene.channel.width_m" in error["msg"]


def test_table_grains_longer_than_the_reservoir_refused(body, error_locs):
    body["scene"]["channel"].update(width_m=0.3, reservoir_length_m=0.1)
    body["scene"]["particles"]["psd"] = {"kind": "table", "radius_m": [0.01, 0.06],
                                         "cumulative_fraction": [0.0, 1.0], "basis": "number"}
    body["scene"]["particles"]["count"] = 2
    errors = error_locs(SimulationRequest, body)
    error = errors[("scene", "particles", "psd", "radius_m", 1)]
    assert "scene.channel.reservoir_length_m" in error["msg"] and len(errors) == 1


def test_column_must_fit_under_the_channel_height(body, error_locs):
    # Hand: N_max = H phi A / (4/3 pi R^3) = 0.35 * 0.58 * 0.15 * 0.15 / 4.18879e-6 = 1090.4
    body["scene"]["particles"]["count"] = 1090
    SimulationRequest.model_validate(body)
    body["scene"]["particles"]["count"] = 1091
    error = error_locs(SimulationRequest, body)[("scene", "particles", "count")]
    assert error["type"] == "column_fit"
    assert "scene.channel.height_m" in error["msg"] and "at most about 1090" in error["msg"]


def test_column_fit_also_checked_for_total_mass(body, error_locs):
    del body["scene"]["particles"]["count"]
    body["scene"]["particles"]["total_mass_kg"] = 2000 * 0.35 * 0.58 * 0.15 * 0.15 * 1.01
    error = error_locs(SimulationRequest, body)[("scene", "particles", "total_mass_kg")]
    assert error["type"] == "column_fit"


def test_field_spacing_must_be_below_the_channel_size(body, error_locs):
    body["observables"] = {"fields": {"spacing_m": 0.5}}
    error = error_locs(SimulationRequest, body)[("observables", "fields", "spacing_m")]
    assert "scene.channel.height_m" in error["msg"]


# --- run control -----------------------------------------------------------------------

def test_output_interval_below_end_time(body, error_locs):
    body["run"]["output_interval_s"] = 2.5
    error = error_locs(SimulationRequest, body)[("run", "output_interval_s")]
    assert "run.end_time_s" in error["msg"]


def test_dt_forms_are_exclusive_and_default(body, error_locs):
    body["run"]["dt_s"] = 1e-5
    error = error_locs(SimulationRequest, body)[("run", "dt_s")]
    assert error["type"] == "mutually_exclusive" and "run.dt_fraction_of_tc" in error["msg"]
    del body["run"]["dt_fraction_of_tc"]
    run = SimulationRequest.model_validate(body).run
    assert run.dt_s == 1e-5 and run.dt_fraction_of_tc is None
    del body["run"]["dt_s"]
    assert SimulationRequest.model_validate(body).run.dt_fraction_of_tc == DEFAULT_DT_FRACTION_OF_TC
    body["run"]["dt_s"] = None  # explicit null means "not given" too
    assert SimulationRequest.model_validate(body).run.dt_fraction_of_tc == DEFAULT_DT_FRACTION_OF_TC


def test_dt_s_not_above_output_interval(body, error_locs):
    del body["run"]["dt_fraction_of_tc"]
    body["run"]["dt_s"] = 0.06
    assert "run.output_interval_s" in error_locs(SimulationRequest, body)[("run", "dt_s")]["msg"]


def test_trajectory_interval_needs_particles_and_a_sane_value(body, error_locs):
    body["run"]["trajectory_interval_s"] = 0.1
    error = error_locs(SimulationRequest, body)[("run", "trajectory_interval_s")]
    assert error["type"] == "unused_parameter" and '"particles"' in error["msg"]
    body["outputs"].append("particles")
    assert SimulationRequest.model_validate(body).trajectory_interval_s() == 0.1
    body["run"]["trajectory_interval_s"] = 0.01  # finer than output_interval_s = 0.05
    assert error_locs(SimulationRequest, body)[("run", "trajectory_interval_s")]["type"] == "interval"
    del body["run"]["trajectory_interval_s"]
    assert SimulationRequest.model_validate(body).trajectory_interval_s() == 0.05


def test_settling_times_ordered(body, error_locs):
    body["run"]["settling"] = {"min_time_s": 3.0, "max_time_s": 2.0}
    error = error_locs(SimulationRequest, body)[("run", "settling", "min_time_s")]
    assert "run.settling.max_time_s" in error["msg"]


def test_ensemble_seeds_distinct(body, error_locs):
    body["run"]["seeds"] = [2, 1, 2]
    errors = error_locs(SimulationRequest, body)
    assert set(errors) == {("run", "seeds", 1), ("run", "seeds", 2)}
    body["run"]["seeds"] = [2, 3]
    assert SimulationRequest.model_validate(body).run.all_seeds == [1, 2, 3]


# --- outputs and observables -----------------------------------------------------------

def test_outputs_known_and_distinct(body, error_locs):
    body["outputs"] = ["runout", "velocity"]
    assert error_locs(SimulationRequest, body)[("outputs", 1)]["type"] == "literal_error"
    body["outputs"] = ["runout", "peaks", "runout"]
    assert error_locs(SimulationRequest, body)[("outputs", 2)]["type"] == "duplicate"
    del body["outputs"]
    assert SimulationRequest.model_validate(body).outputs == ["runout", "profiles", "fields", "peaks"]


def test_observable_blocks_only_with_their_outputs(body, error_locs):
    body["outputs"] = ["runout"]
    body["observables"] = {"fields": {"cutoff_multiple": 4}, "profiles": {"bin_width_m": 0.02}}
    errors = error_locs(SimulationRequest, body)
    assert set(errors) == {("observables", "fields"), ("observables", "profiles")}
    body["outputs"] = ["peaks", "profiles"]  # peaks alone computes (but does not store) fields
    request = SimulationRequest.model_validate(body)
    assert request.computes_fields and "fields" not in request.outputs


def test_scene_dependent_defaults_resolve_from_the_largest_radius(body):
    body["scene"]["particles"]["psd"] = TABLE
    request = SimulationRequest.model_validate(body)
    grid = request.field_grid()
    assert (grid.spacing_m, grid.kernel_width_m, grid.cutoff_multiple) == (0.015, 0.015, 3.0)
    assert request.profile_bin_width_m() == 0.03
    assert request.trajectory_interval_s() is None


def test_requests_are_frozen(body):
    request = SimulationRequest.model_validate(body)
    with pytest.raises(ValidationError):
        request.run.seed = 2


def test_errors_serialise_for_problem_json(body):
    body["scene"]["particles"]["count"] = 5000
    body["run"]["output_interval_s"] = 3.0
    with pytest.raises(ValidationError) as info:
        SimulationRequest.model_validate(body)
    assert {tuple(e["loc"]) for e in info.value.errors()} == {
        ("scene", "particles", "count"), ("run", "output_interval_s")}
    assert '"column_fit"' in info.value.json()
