"""runout.footprint counts without building: checked against what the run would build."""

import numpy as np
import pytest

from api_schemas import get_preset
from api_schemas.request import SimulationRequest
from engine.column import ColumnScene, build_column, output_steps
from runout.footprint import (
    SPRING_COLUMN_BYTES_PER_PARTICLE,
    THREADED_TORQUE_BYTES_PER_PARTICLE,
    engine_bytes_per_particle,
    stops,
)
from runout.pipeline import request_channel
from runout.plan import plan, scene_laws


@pytest.mark.parametrize("period_s,dt_s,total", [
    (0.02, 2.9e-5, 86910), (0.05, 1e-5, 20000), (1e-9, 1e-5, 3000), (0.3, 0.01, 30), (0.011, 0.001, 100),
    (0.5, 0.1, 3), (2.0, 0.1, 10)])
def test_stop_count_bounds_the_schedule_the_collapse_fires(period_s, dt_s, total):
    built = len(output_steps(period_s, dt_s, total))
    assert built <= stops(period_s, dt_s, total) <= built + 1


def _with_friction(modes: str):
    """paper-mono-a1.1 with only the named friction modes (S, R, T) on."""
    body = get_preset("paper-mono-a1.1").as_json()
    for letter, mode in (("S", "tangential"), ("R", "rolling"), ("T", "torsion")):
        if letter not in modes:
            body["scene"]["contact"][mode]["friction"] = 0.0
    return SimulationRequest.model_validate(body)


@pytest.mark.parametrize("modes", ["SRT", "S", ""])
@pytest.mark.parametrize("threaded", [False, True])
def test_the_engine_memory_estimate_bounds_the_arrays_of_the_laws_modes(modes, threaded):
    """The admission's engine bytes a particle bound what the engine builds for the law,
    and follow its springs: a frictionless scene is counted without the 9 columns it does
    not store, so that a large one is not refused for memory it never takes."""
    request = _with_friction(modes)
    the_plan = plan(request)
    law, wall_law = scene_laws(request)
    radii = np.full(the_plan.particle_count, request.scene.particles.psd.radius_m)
    scene = ColumnScene(request_channel(request), radii, request.scene.material.density_kg_m3, law,
                        the_plan.dt_s, wall_law=wall_law, threaded=threaded)
    sim = build_column(scene, np.random.default_rng(1))
    assert sim.hist.shape[1] == 3 * len(modes)
    measured = sim.array_bytes / sim.particle_count
    estimate = engine_bytes_per_particle(request, threaded)
    assert measured <= estimate < 1.5 * measured + 256
    if modes != "SRT":
        gap = engine_bytes_per_particle(_with_friction("SRT"), threaded) - estimate
        torque_slots = THREADED_TORQUE_BYTES_PER_PARTICLE if threaded and not modes else 0
        assert gap == SPRING_COLUMN_BYTES_PER_PARTICLE * 3 * (3 - len(modes)) + torque_slots
