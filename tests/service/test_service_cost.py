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
    # settling at most 10 s (default) at its own step t_c/25 + 2.5 s collapse at t_c/50,
    # each rounded up to whole steps
    expected_steps = math.ceil(2.5 / estimate.dt_s) + math.ceil(10.0 / (0.04 * t_c))
    assert estimate.steps == expected_steps and estimate.particles == 500
    assert estimate.particle_steps == 500 * expected_steps


def test_time_limits_follow_the_estimate_within_bounds():
    settings = Settings(assumed_particle_steps_per_s=1e6, time_limit_factor=4, min_time_limit_s=60,
                        max_time_limit_s=3600, hard_time_limit_grace_s=30)
    small = cost.estimate(SimulationRequest.model_validate(tiny_request()), settings)
    assert small.soft_time_limit_s == 60 and small.hard_time_limit_s == 90
    big = cost.estimate(get_preset("paper-mono-a2.2"), settings)
    # the limits come from the worst case (longest settling, conservative throughput) ...
    assert big.upper_bound_wall_time_s == settings.fixed_cost_s + big.particle_steps / 1e6
    assert big.soft_time_limit_s == min(3600, 4 * big.upper_bound_wall_time_s)
    # ... the estimate from the expected settling at the calibrated throughput
    assert big.estimated_wall_time_s == (settings.fixed_cost_s + big.particle_steps_expected
                                         / settings.calibrated_particle_steps_per_s)
    assert big.particle_steps_expected < big.particle_steps


def test_every_exceeded_limit_is_named_by_its_field():
    request = get_preset("paper-mono-a1.1")
    estimate = cost.estimate(request, Settings())
    tight = Settings(max_particles=499, max_end_time_s=2.0, max_steps=estimate.steps - 1,
                     max_particle_steps=estimate.particle_steps - 1)
    fields = [b.field for b in cost.exceeded_limits(request, estimate, tight)]
    assert fields == ["scene.particles.count", "run.end_time_s", "run.dt_fraction_of_tc", "scene.particles"]
    assert cost.exceeded_limits(request, estimate, Settings()) == []


def preset_with(name="paper-mono-a1.1", **blocks):
    body = get_preset(name).as_json()
    for key, value in blocks.items():
        body[key] = {**body.get(key, {}), **value} if isinstance(value, dict) else value
    return SimulationRequest.model_validate(body)


def test_bytes_and_memory_are_counted_from_grid_frames_and_particles():
    base = cost.estimate(preset_with(), Settings())
    from engine.observables.coarse_grain import default_grid

    request = preset_with(observables={"fields": {"spacing_m": 1e-3}})
    fine = cost.estimate(request, Settings())
    channel = request.scene.channel  # counted without building it; built here to check
    y, z = default_grid(channel.length_m, channel.height_m, 1e-3)
    assert fine.field_grid_points == y.size * z.size
    assert fine.field_grid_points > 20 * base.field_grid_points
    assert fine.output_bytes > 20 * (base.output_bytes - 2 * 2**20) > 0
    assert fine.worker_memory_bytes > base.worker_memory_bytes
    # an output at every step is 127 frames -> one per step
    dense = cost.estimate(preset_with(run={"output_interval_s": 1e-9}), Settings())
    assert dense.output_frames >= math.ceil(2.5 / dense.dt_s)
    traj = cost.estimate(preset_with(outputs=["runout", "particles"]), Settings())
    assert traj.trajectory_frames == traj.output_frames and traj.output_bytes > 127 * 500 * 72


def test_big_outputs_and_memory_are_refused_naming_the_field():
    settings = Settings()
    huge = preset_with(observables={"fields": {"spacing_m": 1e-5}})
    broken = cost.exceeded_limits(huge, cost.estimate(huge, settings), settings)
    assert [b.field for b in broken] == ["observables.fields.spacing_m"] * 2
    assert "RUNOUT_MAX_OUTPUT_BYTES" in broken[0].message and broken[0].limit == settings.max_output_bytes
    assert "RUNOUT_MAX_WORKER_MEMORY_BYTES" in broken[1].message
    every_step = preset_with(run={"output_interval_s": 1e-9, "trajectory_interval_s": 1e-9},
                             outputs=["runout", "particles"])
    broken = cost.exceeded_limits(every_step, cost.estimate(every_step, settings), settings)
    assert [b.field for b in broken] == ["run.trajectory_interval_s"]


def test_step_counts_that_cannot_be_counted_are_refused():
    for dt in (5e-324, 1e-300):
        request = preset_with(run={"dt_s": dt, "dt_fraction_of_tc": None})
        try:
            cost.estimate(request, Settings())
        except cost.RequestNotRunnable as exc:
            assert exc.field == "run.dt_s" and "finite" in str(exc)
        else:
            raise AssertionError(f"dt_s = {dt} was estimated")


def test_the_settling_time_step_counts_its_own_steps_and_is_refused_by_its_own_field():
    base = cost.estimate(preset_with(run={"settling": {"dt_fraction_of_tc": None}}), Settings())
    coarse = cost.estimate(preset_with(run={"settling": {"dt_fraction_of_tc": 0.08}}), Settings())
    # 10 s of settling at most: null steps it with the run's t_c/50, 0.08 at t_c/12.5
    assert coarse.dt_s == base.dt_s
    assert base.steps == math.ceil(2.5 / base.dt_s) + math.ceil(10.0 / base.dt_s)
    assert coarse.steps == math.ceil(2.5 / base.dt_s) + math.ceil(10.0 / (4 * base.dt_s))
    # never finer than the run's own step: a run at t_c/10 settles at t_c/10
    slow = cost.estimate(preset_with(run={"dt_fraction_of_tc": 0.1}), Settings())
    assert slow.steps == math.ceil(2.5 / slow.dt_s) + math.ceil(10.0 / slow.dt_s)
    try:
        cost.estimate(preset_with(run={"settling": {"dt_fraction_of_tc": 0.9}}), Settings())
    except cost.TimeStepTooLarge as exc:
        assert cost.dt_field(preset_with(), exc) == "run.settling.dt_fraction_of_tc"
    else:
        raise AssertionError("an unstable settling time step was estimated")


def test_a_law_too_stiff_for_the_default_settling_step_settles_with_the_run_s():
    """The default t_c/25 is dropped, not refused, when a stiff spring makes it unstable;
    another coarse step asked for is refused, naming its field."""
    from runout.plan import plan

    body = get_preset("paper-mono-a1.1").as_json()
    body["scene"]["contact"]["tangential"]["stiffness_n_m"] = 4e5
    p = plan(SimulationRequest.model_validate(body))
    assert p.settle_dt_s == p.dt_s  # t_c/25 exceeds this law's stable limit
    body["run"]["settling"]["dt_fraction_of_tc"] = 0.05
    try:
        cost.estimate(SimulationRequest.model_validate(body), Settings())
    except cost.TimeStepTooLarge as exc:
        assert cost.dt_field(preset_with(), exc) == "run.settling.dt_fraction_of_tc"
    else:
        raise AssertionError("an explicit unstable settling step was estimated")
