"""Run-time guards: each trips on its own quantity, warnings are deduplicated, logs kept."""

import numpy as np
import pytest

from engine.column import Channel
from engine.contact_law import ContactLaw
from engine.errors import SimulationFailed
from engine.guards import make_guards
from engine.simulation import Simulation
from engine.walls import channel_walls

BOX = Channel(length_m=0.2, width_m=0.1, height_m=0.3, reservoir_length_m=0.1)
R = 0.005


def sphere(z=0.05, law=ContactLaw(2e4)):
    walls = [w for w in channel_walls(BOX.length_m, BOX.width_m, BOX.reservoir_length_m) if w.name != "gate"]
    return Simulation(np.array([[0.05, 0.1, z]]), np.array([R]), 2000.0, law, walls, 1e-5)


def test_energy_rise_fails_naming_quantity_time_and_particle():
    sim = sphere()
    guard = make_guards(BOX, sim=sim)
    sim.run(100, check=guard)
    sim.vel[0, 2] = 3.0  # energy from nowhere: what a blow-up looks like between checks
    with pytest.raises(SimulationFailed) as err:
        guard(sim)
    assert err.value.quantity == "energy" and err.value.particle == 0
    assert err.value.time_s == pytest.approx(sim.time_s)
    log = err.value.diagnostics["energy_log"]
    assert {"kinetic_j", "potential_j", "elastic_j", "total_j"} <= set(log[-1])


def test_free_fall_keeps_the_balance():
    sim = sphere()
    sim.run(5000, check=make_guards(BOX, sim=sim), chunk_wall_s=0.001)
    totals = [e["total_j"] for e in sim.energy_log]
    assert len(totals) > 2 and np.ptp(totals) < 1e-9 * abs(totals[0])


def test_particle_through_the_floor_fails():
    sim = sphere(z=-0.6 * R)
    with pytest.raises(SimulationFailed) as err:
        make_guards(BOX, sim=sim, energy_tolerance=1e9)(sim)
    assert err.value.quantity == "position"


def test_overlap_warns_once_then_fails():
    sim = sphere(z=0.0)
    guard = make_guards(BOX, sim=sim, energy_tolerance=1e9)
    sim.stats[sim.k.ST_MAX_OVERLAP_RATIO] = 0.2
    guard(sim)
    sim.stats[sim.k.ST_MAX_OVERLAP_RATIO] = 0.3
    guard(sim)
    assert len(sim.warnings) == 1 and "soft contact" in sim.warnings[0] and "30.0%" in sim.warnings[0]
    sim.stats[sim.k.ST_MAX_OVERLAP_RATIO] = 0.6
    with pytest.raises(SimulationFailed) as err:
        guard(sim)
    assert err.value.quantity == "overlap" and err.value.particle == 0


def test_the_guards_one_pass_agrees_with_the_numpy_forms():
    """RunGuards reads the state in one compiled pass (engine.guards._state_pass): its
    kinetic and gravitational energies are the simulation's to rounding, and the particle
    it finds outside the channel and its finiteness are the numpy formula's (and
    domain_guard's) and check_finite's, on random states with particles beyond each face."""
    from engine.guards import DOMAIN_TOLERANCE, _channel_box, _state_pass, domain_guard

    rng = np.random.default_rng(7)
    n = 300
    pos = rng.uniform([0.0, 0.0, 0.0], [BOX.width_m, BOX.length_m, BOX.height_m], (n, 3))
    sim = Simulation(pos, np.full(n, R * 0.5), 2000.0, ContactLaw(2e4), [], 1e-5)
    sim.vel[:] = rng.normal(0.0, 0.3, (n, 3))
    sim.omg[:] = rng.normal(0.0, 30.0, (n, 3))
    box = _channel_box(BOX)

    def one_pass():
        return _state_pass(sim.pos, sim.vel, sim.omg, sim.mass, sim.inertia_kg_m2, sim.rad,
                           sim.gravity, box, DOMAIN_TOLERANCE)

    def first_outside():
        """The numpy formula, and domain_guard's answer, which must agree with it."""
        slack = DOMAIN_TOLERANCE * sim.rad
        p = sim.pos
        bad = ((p[:, 0] < -slack) | (p[:, 0] > BOX.width_m + slack)
               | (p[:, 1] < -slack) | (p[:, 1] > BOX.length_m + slack) | (p[:, 2] < -slack))
        expected = int(np.argmax(bad)) if bad.any() else -1
        try:
            domain_guard(BOX)(sim)
            found = -1
        except SimulationFailed as exc:
            assert exc.quantity == "position"
            found = exc.particle
        assert found == expected
        return expected

    finite, kinetic, potential, outside = one_pass()
    assert finite and outside == -1 == first_outside()
    assert kinetic == pytest.approx(sim.kinetic_energy_j(), rel=1e-13)
    assert potential == pytest.approx(sim.potential_energy_j(), rel=1e-13)
    slack = DOMAIN_TOLERANCE * sim.rad[0]
    for axis, beyond in ((0, -1.01 * slack), (0, BOX.width_m + 1.01 * slack), (1, -1.01 * slack),
                         (1, BOX.length_m + 1.01 * slack), (2, -1.01 * slack)):
        for i in sorted(rng.choice(n, 3, replace=False)):
            sim.pos[i, axis] = beyond
        assert one_pass()[3] == first_outside() >= 0
        sim.pos[:] = pos
    inside_by_a_hair = sim.pos.copy()
    sim.pos[5, 2] = -0.99 * slack  # within the tolerance: not outside
    assert one_pass()[3] == -1 == first_outside()
    sim.pos[:] = inside_by_a_hair
    for array in (sim.pos, sim.vel, sim.omg):
        kept = array[17, 1]
        array[17, 1] = np.nan
        assert not one_pass()[0]
        with pytest.raises(SimulationFailed) as err:
            sim.check_finite()
        assert err.value.particle == 17
        array[17, 1] = kept
    sim.vel[3, 0] = np.inf
    assert not one_pass()[0]
