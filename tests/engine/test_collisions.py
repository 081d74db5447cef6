"""Measured collisions against theory: t_c, r, energy and momentum."""

import numpy as np
import pytest

from engine.contact_law import ContactLaw, collision_time_s, restitution, seed_table1_law
from engine.simulation import Simulation

from .helpers import FLOOR, RHO, R, elastic_law

M = 4 / 3 * np.pi * R**3 * RHO


def head_on(law, dt, v=0.5, omega=None, offset=0.0):
    pos = np.array([[0.5, 0.5, 0.5], [0.5 + offset, 0.5 + 2 * R + 1e-6, 0.5]])
    vel = np.array([[0, v, 0], [0, -v, 0]], float)
    return Simulation(pos, np.array([R, R]), RHO, law, [], dt, gravity_m_s2=0.0, velocity_m_s=vel,
                      angular_velocity_rad_s=omega)


def measure_contact(sim, overlap_fn, max_steps=100000):
    """Step one at a time; returns (contact duration, steps in contact)."""
    in_contact = 0
    started = False
    for _ in range(max_steps):
        sim.step(1)
        if overlap_fn(sim) > 0:
            started = True
            in_contact += 1
        elif started:
            break
    return in_contact * sim.dt_s


def test_pair_collision_time_and_restitution_match_theory():
    law = seed_table1_law()
    tc = collision_time_s(2e4, 0.5, M / 2)
    sim = head_on(ContactLaw(2e4, 0.5), tc / 200)
    duration = measure_contact(sim, lambda s: 2 * R - np.linalg.norm(s.pos[0] - s.pos[1]))
    assert duration == pytest.approx(tc, rel=0.01)
    r = (sim.vel[1, 1] - sim.vel[0, 1]) / (2 * 0.5)
    assert r == pytest.approx(restitution(2e4, 0.5, M / 2), rel=0.01)
    assert r == pytest.approx(0.918, abs=0.005)
    del law


def test_bounce_on_floor_matches_wall_theory():
    tc = collision_time_s(2e4, 0.5, M)
    sim = Simulation(np.array([[0.5, 0.5, R + 1e-6]]), np.array([R]), RHO, ContactLaw(2e4, 0.5), FLOOR,
                     tc / 200, gravity_m_s2=0.0, velocity_m_s=np.array([[0, 0, -1.0]]))
    duration = measure_contact(sim, lambda s: R - s.pos[0, 2])
    assert duration == pytest.approx(tc, rel=0.01)
    assert sim.vel[0, 2] == pytest.approx(restitution(2e4, 0.5, M), rel=0.01)
    assert sim.vel[0, 2] == pytest.approx(0.941, abs=0.005)


def test_undamped_pair_collision_conserves_energy_and_momentum():
    tc = collision_time_s(2e4, 0.0, M / 2)
    sim = head_on(elastic_law(), tc / 50, v=0.7)
    e0 = sim.kinetic_energy_j()
    sim.step(int(3 * tc / sim.dt_s))
    # bound: 1e-4 of the kinetic energy after one contact at dt = t_c/50 (Verlet's O(dt^2))
    assert sim.kinetic_energy_j() == pytest.approx(e0, rel=1e-4)
    assert np.abs(sim.mass @ sim.vel).max() < 1e-15


def test_bouncing_sphere_without_damping_keeps_its_total_energy():
    tc = collision_time_s(2e4, 0.0, M)
    sim = Simulation(np.array([[0.5, 0.5, 0.05]]), np.array([R]), RHO, elastic_law(), FLOOR, tc / 50)
    e0 = sim.kinetic_energy_j() + sim.potential_energy_j()
    worst, top = 0.0, 0.0
    for k in range(2000):  # ~ 10 bounces
        sim.step(10)
        e = sim.kinetic_energy_j() + sim.potential_energy_j() + sim.elastic_energy_j()
        worst = max(worst, abs(e - e0) / e0)
        if k > 1600:
            top = max(top, sim.pos[0, 2])
    assert worst < 2e-3  # bound: 0.2% of E, the O((omega dt)^2) Verlet oscillation inside contacts
    assert top == pytest.approx(0.05, abs=1e-4)  # still bouncing to its start height


def test_oblique_spinning_collision_with_full_friction_conserves_momenta():
    law = seed_table1_law()
    tc = collision_time_s(2e4, 0.5, M / 2)
    omega = np.array([[30.0, -10.0, 5.0], [-4.0, 20.0, 8.0]])
    sim = head_on(law, tc / 50, v=0.4, omega=omega, offset=0.6 * R)
    inertia = 0.4 * M * R**2

    def momenta(s):
        p = s.mass @ s.vel
        L = (s.mass[:, None] * np.cross(s.pos, s.vel)).sum(axis=0) + inertia * s.omg.sum(axis=0)
        return p, L

    p0, L0 = momenta(sim)
    sim.step(int(4 * tc / sim.dt_s))
    p1, L1 = momenta(sim)
    assert np.allclose(p1, p0, atol=1e-15)
    assert np.allclose(L1, L0, atol=1e-12 * max(1e-9, np.abs(L0).max()) + 1e-17)
    assert not np.allclose(sim.omg, omega)  # friction did act


def test_walls_use_their_own_law_when_given():
    wall_law = ContactLaw(5e4, 2.0)
    tc = collision_time_s(5e4, 2.0, M)
    sim = Simulation(np.array([[0.5, 0.5, R + 1e-6]]), np.array([R]), RHO, ContactLaw(2e4, 0.5), FLOOR,
                     tc / 200, wall_law=wall_law, gravity_m_s2=0.0, velocity_m_s=np.array([[0, 0, -1.0]]))
    duration = measure_contact(sim, lambda s: R - s.pos[0, 2])
    assert duration == pytest.approx(tc, rel=0.01)
    assert sim.vel[0, 2] == pytest.approx(restitution(5e4, 2.0, M), rel=0.01)


@pytest.mark.parametrize("damped", [False, True])
def test_energy_balance_closes_with_dissipation_tracked(damped):
    """kinetic + gravitational + elastic + dissipated = initial, through bounces and friction."""
    law = seed_table1_law() if damped else elastic_law()
    tc = collision_time_s(2e4, 0.5, M / 2)
    pos = np.array([[0.5, 0.5, 0.03], [0.5, 0.505, 0.06]])
    sim = Simulation(pos, np.array([R, R]), RHO, law, FLOOR, tc / 50,
                     velocity_m_s=np.array([[0, 0.3, -1.0], [0.1, -0.2, -2.0]]),
                     angular_velocity_rad_s=np.array([[5.0, 0, 3.0], [0, 0, -4.0]]))
    sim.reset_energy_account()
    e0 = sim.energy_terms()["total_j"]
    dissipated = []
    for _ in range(20):
        sim.step(1000)
        terms = sim.energy_terms()
        assert terms["total_j"] == pytest.approx(e0, rel=1e-9)
        dissipated.append(terms["dissipated_j"])
    if damped:
        assert dissipated[-1] > 0.3 * e0 and np.all(np.diff(dissipated) >= -1e-12 * e0)
    else:  # nothing dissipates: what is left is Verlet's bounded shadow-energy wobble
        assert np.abs(dissipated).max() < 1e-3 * e0
