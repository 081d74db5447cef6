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
