"""The cost estimate and the limits checked before a job is queued."""

from __future__ import annotations

import math

from service_support import tiny_request

from api_schemas import SimulationRequest, get_preset
from service import cost
from service.settings import Settings


def test_seed_case_time_step_and_steps_by_hand():
    request = get_preset("paper-mono-a1.1")
    estimate = cost.estimate(request, Settings())
    # Lightest pair: m = 4/3 pi (0.01 m)^3 2000 kg/m^3 = 8.3776e-3 kg, m_eff = m/2;
    # t_c = pi / sqrt(k/m_eff - (gamma/(2 m_eff))^2) with k = 2e4 N/m, gamma = 0.5 N s/m.
    m_eff = 0.5 * 4.0 / 3.0 * math.pi * 0.01**3 * 2000.0
    t_c = math.pi / math.sqrt(2e4 / m_eff - (0.5 / (2 * m_eff)) ** 2)
    assert math.isclose(t_c, 1.4383e-3, rel_tol=1e-4)
    assert math.isclose(estimate.collision_time_s, t_c, rel_tol=1e-9)
    assert math.isclose(estimate.dt_s, 0.02 * t_c, rel_tol=1e-9)
    # settling at most 10 s (default) + 2.5 s collapse, each rounded up to whole steps
    expected_steps = math.ceil(2.5 / estimate.dt_s) + math.ceil(10.0 / estimate.dt_s)
    assert estimate.steps == expected_steps and estimate.particles == 500
    assert estimate.particle_steps == 500 * expected_steps


def test_time_limits_follow_the_estimate_within_bounds():
    settings = Settings(assumed_particle_steps_per_s=1e6, time_limit_factor=4, min_time_limit_s=60,
                        max_time_limit_s=3600, hard_time_limit_grace_s=30)
    small = cost.estimate(SimulationRequest.model_validate(tiny_request()), settings)
    assert small.soft_time_limit_s == 60 and small.hard_time_limit_s == 90
    big = cost.estimate(get_preset("paper-mono-a2.2"), settings)
    assert big.estimated_wall_time_s == big.particle_steps / 1e6
    assert big.soft_time_limit_s == min(3600, 4 * big.estimated_wall_time_s)


def test_every_exceeded_limit_is_named_by_its_field():
    request = get_preset("paper-mono-a1.1")
    estimate = cost.estimate(request, Settings())
    tight = Settings(max_particles=499, max_end_time_s=2.0, max_steps=estimate.steps - 1,
                     max_particle_steps=estimate.particle_steps - 1)
    fields = [b.field for b in cost.exceeded_limits(request, estimate, tight)]
    assert fields == ["scene.particles.count", "run.end_time_s", "run.dt_fraction_of_tc", "scene.particles"]
    assert cost.exceeded_limits(request, estimate, Settings()) == []
