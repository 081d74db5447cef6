"""A column under Hertz-Mindlin end to end (issue 26 section 2): the kernel variant it
compiles, contact.derived and the time step from the Hertz contact duration."""

from __future__ import annotations

import math

import pytest

from api_schemas import SimulationRequest, get_preset
from engine.contact.hertz_mindlin import effective_modulus_pa, rayleigh_time_s
from engine.verification.analytic import hertz_elastic_impact
from runout import pipeline
from runout.plan import plan, scene_laws


def hertz_tiny(**hm) -> SimulationRequest:
    body = {
        "scene": {
            "channel": {"length_m": 0.3, "width_m": 0.04, "height_m": 0.12, "reservoir_length_m": 0.05},
            "material": {"density_kg_m3": 2000},
            "particles": {"psd": {"kind": "table", "radius_m": [0.004, 0.006], "cumulative_fraction": [0, 1],
                                  "basis": "number"}, "count": 40},
            "contact": {"model": "hertz_mindlin",
                        "hertz_mindlin": {"young_modulus_pa": 1e6, "poisson_ratio": 0.3, "restitution": 0.6,
                                          "sliding_friction": 0.4, **hm}},
            "gravity_m_s2": 9.81,
        },
        "run": {"end_time_s": 0.1, "output_interval_s": 0.02, "seed": 1,
                "settling": {"min_time_s": 0.05, "max_time_s": 0.2}},
        "outputs": ["runout"],
    }
    return SimulationRequest.model_validate(body)


def test_the_laws_follow_the_materials_and_walls_of_another_material_change_only_the_wall_law():
    law, wall_law = scene_laws(hertz_tiny(wall={"young_modulus_pa": 2e11, "poisson_ratio": 0.29,
                                                 "restitution": 0.3}))
    assert law.effective_modulus_pa == pytest.approx(1e6 / (2 * (1 - 0.09)))
    assert wall_law.effective_modulus_pa == pytest.approx(effective_modulus_pa(1e6, 0.3, 2e11, 0.29))
    assert (law.restitution, wall_law.restitution) == (0.6, 0.3)
    assert wall_law.sliding_friction == 0.4  # left out: the particles'
    assert not law.modes()["rolling"] and law.modes()["sliding"]


def test_the_time_step_is_a_fraction_of_the_hertz_duration_at_the_fall_speed():
    request = hertz_tiny()
    p = plan(request)
    v = math.sqrt(2 * 9.81 * 0.12)
    m = 4 / 3 * math.pi * 0.004**3 * 2000
    e_star = 1e6 / (2 * (1 - 0.09))
    t_h = min(hertz_elastic_impact(e_star, 0.002, m / 2, v)["contact_duration_s"],
              hertz_elastic_impact(e_star, 0.004, m, v)["contact_duration_s"])
    assert p.timing.reference_time_s == pytest.approx(t_h)
    assert p.dt_s == pytest.approx(request.run.dt_fraction_of_tc * t_h)
    assert p.dt_s < 0.4 * p.timing.stable_dt_s


def test_a_hertz_column_runs_and_reports_what_the_engine_used(tmp_path):
    request = hertz_tiny()
    result = pipeline.run_request(request, tmp_path)
    derived = result["contact"]["derived"]
    pp, pw = derived["particle_particle"], derived["particle_wall"]
    assert pp["given_as"] == pw["given_as"] == "hertz_mindlin"
    assert pp["pairs"]["smallest"]["restitution"] == 0.6
    small, large = pp["pairs"]["smallest"], pp["pairs"]["largest"]
    assert small["collision_time_s"] < large["collision_time_s"]  # heavier grains collide longer
    assert pp["rayleigh_time_s"] == pytest.approx(rayleigh_time_s(0.004, 2000, 1e6, 0.3))
    assert result["numerics"]["kernel_variant"].startswith("hertz_mindlin_S")
    assert 0.0 < result["runout"]["final_m"] < 0.3


def test_the_hertz_preset_is_the_seed_column_under_the_named_law():
    preset = get_preset("paper-mono-a1.1-hertz")
    seed = get_preset("paper-mono-a1.1")
    hm = preset.scene.contact.hertz_mindlin
    assert (hm.young_modulus_pa, hm.poisson_ratio, hm.restitution, hm.sliding_friction) == (1e7, 0.3, 0.5, 0.5)
    assert hm.wall is None and preset.scene.contact.torsion is None
    assert preset.scene.contact.rolling.model_dump() == seed.scene.contact.rolling.model_dump()
    assert preset.scene.channel == seed.scene.channel and preset.scene.particles == seed.scene.particles


def test_type_a_rolling_friction_compiles_the_constant_torque_for_pairs_and_walls(tmp_path):
    """hertz_mindlin.rolling_friction: EDEM's type A for both interactions (the wall's own
    mu_r where given), no rolling spring in the variant, and it holds the heap back."""
    law, wall_law = scene_laws(hertz_tiny(rolling_friction=0.2, wall={"rolling_friction": 0.05}))
    assert (law.rolling_torque_friction, wall_law.rolling_torque_friction) == (0.2, 0.05)
    assert law.modes()["rolling_torque"] and not law.modes()["rolling"]
    assert scene_laws(hertz_tiny(rolling_friction=0.2))[1].rolling_torque_friction == 0.2  # left out: the particles'
    result = pipeline.run_request(hertz_tiny(rolling_friction=0.3), tmp_path / "a")
    assert result["numerics"]["kernel_variant"] == "hertz_mindlin_SA-"
    derived = result["contact"]["derived"]
    assert derived["particle_particle"]["rolling"] == {"model": "constant_torque", "friction": 0.3}
    assert derived["particle_wall"]["rolling"] == {"model": "constant_torque", "friction": 0.3}
    free = pipeline.run_request(hertz_tiny(), tmp_path / "b")
    assert result["runout"]["final_m"] <= free["runout"]["final_m"]


def test_rolling_is_given_once():
    from pydantic import ValidationError

    body = hertz_tiny(rolling_friction=0.2).model_dump(mode="json")
    body["scene"]["contact"]["rolling"] = {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.05}
    with pytest.raises(ValidationError, match="rolling resistance once"):
        SimulationRequest.model_validate(body)
    with pytest.raises(ValidationError, match="shares one rolling model|share one rolling model"):
        hertz_tiny(wall={"rolling_friction": 0.1})
