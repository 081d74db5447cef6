"""Diagnostics read the state only, and a change of law or walls keeps every spring."""

import numpy as np
import pytest

from engine.contact_law import collision_time_s, seed_table1_law
from engine.simulation import Simulation
from engine.walls import channel_walls

from .helpers import RHO, R

M = 4 / 3 * np.pi * R**3 * RHO
DT = collision_time_s(2e4, 0.5, M / 2) / 50


def falling_heap(seed=0, n=64):
    """Spheres stacked loosely in the reservoir, shaken and spun: collisions, sliding and
    sticking contacts, the walls and the gate all touched, a few list rebuilds."""
    rng = np.random.default_rng(seed)
    spacing = 2.05 * R
    width = reservoir = 4 * spacing + 1e-3  # 4 x 4 spheres a layer
    grid = np.array([(x, y, z) for z in range(6) for y in range(4) for x in range(4)], float)[:n]
    pos = (grid + 0.5) * spacing + rng.uniform(-0.02 * R, 0.02 * R, grid.shape) + [0, 0, 5e-4]
    return Simulation(pos, np.full(n, R), RHO, seed_table1_law(),
                      channel_walls(2 * reservoir, width, reservoir), DT,
                      velocity_m_s=rng.normal(0.0, 0.05, grid.shape),
                      angular_velocity_rad_s=rng.normal(0.0, 10.0, grid.shape))


def state(sim):
    """Everything the next step reads or the trajectory consists of."""
    m = sim.nb_start[-1]
    return {"pos": sim.pos, "vel": sim.vel, "omg": sim.omg, "frc": sim.frc, "trq": sim.trq,
            "nb_start": sim.nb_start, "nb_j": sim.nb_j[:m], "hist": sim.hist[:m],
            "pflag": sim.pflag[:m], "whist": sim.whist, "wflag": sim.wflag, "stats": sim.stats}


def assert_bitwise_equal(a, b):
    for name in a:
        assert np.array_equal(a[name], b[name]), name


def ask_every_diagnostic(sim):
    sim.current_max_overlap_ratio()
    sim.energy_terms()
    sim.kinetic_energy_j()
    sim.snapshot()
    sim.check_finite()


def test_asking_for_diagnostics_between_chunks_leaves_the_trajectory_bitwise_unchanged():
    plain, asked = falling_heap(), falling_heap()
    assert_bitwise_equal(state(plain), state(asked))
    for _ in range(40):  # 0.058 s: the stack collapses, slides and rolls
        plain.step(50)
        ask_every_diagnostic(asked)
        asked.step(50)
        ask_every_diagnostic(asked)
    assert plain.rebuilds > 0 and (plain.pflag[:plain.nb_start[-1]] == 1).sum() > 10
    assert_bitwise_equal(state(plain), state(asked))


def test_current_overlap_ratio_is_what_the_step_records_at_that_configuration():
    sim = falling_heap()
    sim.step(400)
    sim.reset_overlap_record()
    sim.step(1)  # its forces are computed at the positions it ends on
    assert sim.current_max_overlap_ratio() == pytest.approx(sim.max_overlap_ratio, rel=1e-12)
    assert sim.max_overlap_ratio > 0.0


def test_a_change_of_law_or_walls_keeps_every_spring_and_the_velocities():
    """set_law and remove_wall recompute the forces (dt = 0) and touch nothing else: no
    spring reset at a Coulomb cap, no flag, no velocity; the removed wall's springs go."""
    sim = falling_heap()
    sim.step(2000)
    m = sim.nb_start[-1]
    sliding = np.linalg.norm(sim.hist[:m, 0:3], axis=1) > 0
    assert sliding.sum() > 10  # there are stretched springs to lose
    before = {k: v.copy() for k, v in state(sim).items()}
    sim.set_law(seed_table1_law())  # the same law: forces as the step left them
    after = state(sim)
    for name in ("pos", "vel", "omg", "hist", "pflag", "whist", "wflag"):
        assert np.array_equal(after[name], before[name]), name
    # evaluated with the half-step velocities the step used (the full-step ones would
    # change every dashpot force by gamma dt/2 dv/dt)
    scale = np.abs(before["frc"]).max()
    assert np.abs(after["frc"] - before["frc"]).max() < 1e-10 * scale
    assert np.abs(after["trq"] - before["trq"]).max() < 1e-10 * np.abs(before["trq"]).max()
    gate = [w.name for w in sim.walls].index("gate")
    kept = [k for k in range(len(sim.walls)) if k != gate]
    sim.remove_wall("gate")
    without_gate = sim.frc.copy()
    sim.set_law(seed_table1_law())  # a second refresh in the same pause changes nothing more
    assert np.abs(sim.frc - without_gate).max() < 1e-10 * scale
    for name in ("pos", "vel", "omg", "hist", "pflag"):
        assert np.array_equal(state(sim)[name], before[name]), name
    assert np.array_equal(sim.whist, before["whist"][:, kept])
    assert np.array_equal(sim.wflag, before["wflag"][:, kept])


@pytest.mark.parametrize("name, quantity", [("pos", "position"), ("vel", "velocity"),
                                            ("omg", "angular velocity")])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_check_finite_names_the_first_particle_with_a_non_finite_value(name, quantity, bad):
    from engine.errors import SimulationFailed

    sim = falling_heap()
    getattr(sim, name)[[9, 40], 1] = bad
    with pytest.raises(SimulationFailed) as failure:
        sim.check_finite()
    assert failure.value.particle == 9 and failure.value.quantity == quantity


def test_check_finite_passes_finite_values_whose_sum_overflows():
    sim = falling_heap()
    sim.vel[:, 0] = 1.5e308  # each one finite, the sum is inf: the slow path finds nothing
    sim.check_finite()
