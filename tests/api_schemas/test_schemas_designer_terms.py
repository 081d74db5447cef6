"""Materials a designer can name (issue 26): the normal law as restitution and collision time
(or restitution and stiffness) beside the raw constants, and log-normal / Rosin-Rammler PSDs.
Every new field refused with its path and range; a mix of forms refused naming the fields."""

from __future__ import annotations

import copy
import math

import pytest
from jsonschema import Draft202012Validator
from pydantic import ValidationError

from api_schemas import SimulationRequest, get_preset
from api_schemas.scene import NORMAL_FORMS, LognormalPsd, NormalContact, RosinRammlerPsd

MONO = get_preset("paper-mono-a1.1").as_json()


def _errors(body) -> dict[tuple, dict]:
    with pytest.raises(ValidationError) as info:
        SimulationRequest.model_validate(body)
    return {tuple(e["loc"]): e for e in info.value.errors()}


def _with_normal(normal: dict, walls: bool = False) -> dict:
    body = copy.deepcopy(MONO)
    if walls:
        body["scene"]["contact"]["walls"] = {"normal": normal}
    else:
        body["scene"]["contact"]["normal"] = normal
    return body


# --- the normal law ---------------------------------------------------------------------

@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("normal, form", [
    ({"stiffness_n_m": 2e4, "damping_n_s_m": 0.5}, "stiffness_damping"),
    ({"restitution": 0.9, "collision_time_s": 1e-3}, "restitution_collision_time"),
    ({"restitution": 0.9, "stiffness_n_m": 2e4}, "restitution_stiffness"),
    ({"restitution": 1.0, "collision_time_s": 1e-3}, "restitution_collision_time"),  # e = 1: no dashpot
    ({"restitution": 0.5, "collision_time_s": 1e-3, "damping_n_s_m": None}, "restitution_collision_time"),  # null = absent
])
def test_each_form_is_accepted(normal, form, walls):
    request = SimulationRequest.model_validate(_with_normal(normal, walls))
    block = request.scene.contact.walls.normal if walls else request.scene.contact.normal
    assert block.form == form
    assert SimulationRequest.model_validate(request.as_json()) == request  # round trip, nulls left out


@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("normal, fields, words", [
    ({"stiffness_n_m": 2e4}, ["damping_n_s_m"], "normal.damping_n_s_m is missing"),
    ({"restitution": 0.9}, ["collision_time_s"], "normal.collision_time_s is missing"),
    ({"collision_time_s": 1e-3}, ["restitution"], "normal.restitution is missing"),
    ({}, ["stiffness_n_m", "damping_n_s_m"], "is missing"),
    ({"stiffness_n_m": 2e4, "damping_n_s_m": 0.5, "restitution": 0.9}, ["restitution"],
     "normal.restitution does not go with normal.stiffness_n_m and normal.damping_n_s_m"),
    ({"restitution": 0.9, "collision_time_s": 1e-3, "stiffness_n_m": 2e4}, ["stiffness_n_m"],
     "normal.stiffness_n_m does not go with normal.restitution and normal.collision_time_s"),
    ({"restitution": 0.9, "damping_n_s_m": 0.5}, ["restitution"], "does not go with normal.damping_n_s_m"),
    ({"collision_time_s": 1e-3, "stiffness_n_m": 2e4, "damping_n_s_m": 0.5}, ["collision_time_s"], "does not go"),
    ({"stiffness_n_m": 2e4, "damping_n_s_m": 0.5, "restitution": 0.9, "collision_time_s": 1e-3},
     ["restitution", "collision_time_s"], "does not go"),
])
def test_a_mix_or_an_incomplete_pair_is_refused_naming_the_fields(normal, fields, words, walls):
    prefix = ("scene", "contact", "walls", "normal") if walls else ("scene", "contact", "normal")
    errors = _errors(_with_normal(normal, walls))
    assert sorted(errors) == sorted(prefix + (f,) for f in fields)
    for error in errors.values():
        assert error["type"] == "normal_law_form"
        assert words in error["msg"]
        assert "{restitution, collision_time_s} (e and t_c)" in error["msg"]  # the allowed forms, named


@pytest.mark.parametrize("field, value, kind", [
    ("restitution", 0.0, "greater_than"),
    ("restitution", -0.1, "greater_than"),
    ("restitution", 1.0000001, "less_than_equal"),
    ("collision_time_s", 0.0, "greater_than_equal"),
    ("collision_time_s", 1e-8, "greater_than_equal"),
    ("collision_time_s", 1.5, "less_than_equal"),
])
def test_restitution_and_collision_time_bounds(field, value, kind):
    normal = {"restitution": 0.9, "collision_time_s": 1e-3, field: value}
    errors = _errors(_with_normal(normal))
    loc = ("scene", "contact", "normal", field)
    assert list(errors) == [loc] and errors[loc]["type"] == kind


def test_the_published_schema_states_the_three_forms():
    schema = SimulationRequest.model_json_schema()
    normal = {**schema["$defs"]["NormalContact"], "$defs": schema["$defs"]}
    assert len(normal["oneOf"]) == len(NORMAL_FORMS) and "required" not in normal
    assert any("exactly one of" in rule for rule in normal["x-cross-field-rules"])
    validator = Draft202012Validator(normal)
    fields = ("stiffness_n_m", "damping_n_s_m", "restitution", "collision_time_s")
    values = {"stiffness_n_m": 2e4, "damping_n_s_m": 0.5, "restitution": 0.9, "collision_time_s": 1e-3}
    for mask in range(16):  # every combination of present fields: the schema agrees with the model
        body = {f: values[f] for i, f in enumerate(fields) if mask >> i & 1}
        try:
            NormalContact.model_validate(body)
            accepted = True
        except ValidationError:
            accepted = False
        assert validator.is_valid(body) == accepted, body


# --- log-normal and Rosin-Rammler PSDs ---------------------------------------------------

def _with_psd(psd: dict, **particles) -> dict:
    body = copy.deepcopy(MONO)
    body["scene"]["particles"] = {"psd": psd, **(particles or {"count": 500})}
    return body


LOGNORMAL = {"kind": "lognormal", "d50_m": 0.02, "sigma_g": 1.3, "basis": "mass"}
ROSIN_RAMMLER = {"kind": "rosin_rammler", "d63_m": 0.02, "spread_n": 4.0, "basis": "number"}


@pytest.mark.parametrize("psd", [LOGNORMAL, ROSIN_RAMMLER, {**LOGNORMAL, "lower_fraction": 0.05, "upper_fraction": 0.95}])
def test_analytic_psds_are_accepted_with_their_truncation(psd):
    request = SimulationRequest.model_validate(_with_psd(psd))
    block = request.scene.particles.psd
    assert block.kind == psd["kind"] and block.basis == psd["basis"]
    assert (block.lower_fraction, block.upper_fraction) == (psd.get("lower_fraction", 0.01), psd.get("upper_fraction", 0.99))
    assert 2 * block.max_radius_m == pytest.approx(block.quantile_m(block.upper_fraction), rel=1e-12)
    assert 2 * block.min_radius_m == pytest.approx(block.quantile_m(block.lower_fraction), rel=1e-12)
    assert SimulationRequest.model_validate(request.as_json()) == request


def test_the_lognormal_moments_are_the_closed_form_ones():
    """By mass with d50 and sigma_g, the number distribution is log-normal with median
    d50 exp(-3 ln^2 sigma_g) (Hatch-Choate); untruncated E[d^3] = d_n^3 exp(4.5 ln^2 sigma_g)."""
    wide = LognormalPsd(d50_m=0.02, sigma_g=1.3, basis="mass", lower_fraction=1e-4, upper_fraction=0.9999)
    s = math.log(1.3)
    d_n = 0.02 * math.exp(-3 * s * s)
    mean_d3 = d_n**3 * math.exp(4.5 * s * s)
    assert 8.0 * wide.number_moment(3) == pytest.approx(mean_d3, rel=2e-3)  # truncation at 1e-4 moves it a little


def test_the_column_estimate_and_the_count_from_mass_use_the_analytic_psd():
    body = _with_psd(LOGNORMAL, total_mass_kg=4.189)
    scene = SimulationRequest.model_validate(body).scene
    volume = scene.particles.mean_particle_volume_m3()
    assert scene.particles.expected_count(2000.0) == pytest.approx(4.189 / (2000.0 * volume))
    assert scene.estimated_column_height_m() == pytest.approx(4.189 / 2000.0 / (0.58 * 0.15 * 0.15))
    # too much mass for the reservoir: refused naming total_mass_kg, as for the other PSDs
    errors = _errors(_with_psd(LOGNORMAL, total_mass_kg=40.0))
    assert errors[("scene", "particles", "total_mass_kg")]["type"] == "column_fit"


@pytest.mark.parametrize("psd, loc, kind", [
    ({**LOGNORMAL, "sigma_g": 1.0}, ("sigma_g",), "greater_than_equal"),
    ({**LOGNORMAL, "sigma_g": 6.0}, ("sigma_g",), "less_than_equal"),
    ({**LOGNORMAL, "d50_m": 0.0}, ("d50_m",), "greater_than_equal"),
    ({**LOGNORMAL, "lower_fraction": 0.0}, ("lower_fraction",), "greater_than_equal"),
    ({**LOGNORMAL, "lower_fraction": 0.5}, ("lower_fraction",), "less_than_equal"),
    ({**LOGNORMAL, "upper_fraction": 1.0}, ("upper_fraction",), "less_than_equal"),
    ({**ROSIN_RAMMLER, "spread_n": 0.1}, ("spread_n",), "greater_than_equal"),
    ({**ROSIN_RAMMLER, "spread_n": 25.0}, ("spread_n",), "less_than_equal"),
    ({**ROSIN_RAMMLER, "d63_m": 2.0}, ("d63_m",), "less_than_equal"),
    ({k: v for k, v in LOGNORMAL.items() if k != "basis"}, ("basis",), "missing"),
    ({**LOGNORMAL, "basis": "volume"}, ("basis",), "literal_error"),
    ({**LOGNORMAL, "radius_m": 0.01}, ("radius_m",), "extra_forbidden"),
    ({**ROSIN_RAMMLER, "d50_m": 0.01}, ("d50_m",), "extra_forbidden"),
    # truncated diameters outside [2e-5, 1] m: refused at the truncation that reaches them
    ({**ROSIN_RAMMLER, "d63_m": 2e-4, "spread_n": 0.5}, ("lower_fraction",), "psd_truncation"),
    ({**LOGNORMAL, "d50_m": 0.5, "sigma_g": 5.0, "basis": "number"}, ("upper_fraction",), "psd_truncation"),
])
def test_bad_psd_fields_are_refused_at_their_path(psd, loc, kind):
    errors = _errors(_with_psd(psd))
    path = ("scene", "particles", "psd") + loc
    assert path in errors, errors
    assert errors[path]["type"] == kind
    if kind == "psd_truncation":
        assert "[2e-05, 1] m" in errors[path]["msg"] and loc[0] in errors[path]["msg"]


def test_a_grain_wider_than_the_channel_is_refused_at_the_upper_fraction():
    psd = {**LOGNORMAL, "d50_m": 0.1, "sigma_g": 1.5}
    errors = _errors(_with_psd(psd, count=10))
    error = errors[("scene", "particles", "psd", "upper_fraction")]
    assert error["type"] == "geometry" and "upper_fraction = 0.99" in error["msg"] and "width_m" in error["msg"]


def test_models_publish_their_rules_and_kind_is_required():
    for model in (LognormalPsd, RosinRammlerPsd):
        schema = model.model_json_schema()
        assert schema["required"][0] == "kind" and "basis" in schema["required"]
        assert "lower_fraction < upper_fraction" in schema["x-cross-field-rules"]
