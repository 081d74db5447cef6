"""Sliding, rolling and torsion friction against mechanics-textbook results."""

import math

import numpy as np
import pytest

from engine.contact_law import ContactLaw, FrictionSpring, collision_time_s

from .helpers import R, RHO, one_sphere_on_floor, sliding_law

M = 4 / 3 * math.pi * R**3 * RHO
DT = collision_time_s(2e4, 0.5, M) / 50
G = 9.81


def tilted_gravity(theta_deg):
    t = math.radians(theta_deg)
    return np.array([0.0, G * math.sin(t), -G * math.cos(t)])


# Rolling locked by a strong rolling spring: the sphere behaves like a block on an incline
# (its rolling torque r f_t stays below mu_r |f_n| d_eff = 2 mu_r r |f_n| for tan < 2 mu_r).
LOCKED = FrictionSpring(2e4, 0.5, 5.0)


@pytest.mark.parametrize("mu", [0.3, 0.5])
def test_block_sticks_below_the_friction_angle_and_slides_above(mu):
    law = sliding_law(mu=mu, rolling=LOCKED)
    below = math.degrees(math.atan(mu)) - 2.0
    above = math.degrees(math.atan(mu)) + 4.0
    sim = one_sphere_on_floor(law, DT, gravity_vector=tilted_gravity(below))
    sim.step(int(0.25 / DT))
    y_mid = sim.pos[0, 1]
    sim.step(int(0.25 / DT))
    assert abs(sim.pos[0, 1] - y_mid) < 1e-6 and abs(sim.vel[0, 1]) < 1e-4  # stuck: no creep
    assert abs(sim.pos[0, 1] - 0.5) < 0.02 * R  # only the springs' elastic give
    sim = one_sphere_on_floor(law, DT, gravity_vector=tilted_gravity(above))
    sim.step(int(0.1 / DT))
    v0, t0 = sim.vel[0, 1], sim.time_s
    sim.step(int(0.3 / DT))
    accel = (sim.vel[0, 1] - v0) / (sim.time_s - t0)
    t = math.radians(above)
    assert accel == pytest.approx(G * (math.sin(t) - mu * math.cos(t)), rel=0.02)


def test_sliding_sphere_ends_rolling_at_five_sevenths():
    v0 = 1.0
    sim = one_sphere_on_floor(sliding_law(mu=0.3), DT, velocity=(0, v0, 0))
    sim.step(int(1.0 / DT))  # slip ends after 2 v0 / (7 mu g) = 0.097 s
    assert sim.vel[0, 1] == pytest.approx(5 / 7 * v0, rel=0.01)
    assert -sim.omg[0, 0] * R == pytest.approx(5 / 7 * v0, rel=0.01)  # no slip: v + omega x (-R z) = 0


def rolling_sphere(law, v0=0.5):
    return one_sphere_on_floor(law, DT, velocity=(0, v0, 0), omega=(-v0 / R, 0, 0))


def test_rolling_resistance_stops_a_rolling_sphere():
    law = sliding_law(mu=0.5, rolling=FrictionSpring(2e3, 0.1, 0.05))
    sim = rolling_sphere(law)
    sim.step(int(2.0 / DT))
    assert abs(sim.vel[0, 1]) < 1e-3 and abs(sim.omg[0, 0]) < 0.1


def test_without_rolling_resistance_the_sphere_keeps_rolling():
    sim = rolling_sphere(sliding_law(mu=0.5))
    sim.step(int(2.0 / DT))
    assert sim.vel[0, 1] == pytest.approx(0.5, rel=0.01)
    assert sim.pos[0, 1] == pytest.approx(0.5 + 1.0, rel=0.01)


def test_torsion_resistance_stops_a_spinning_sphere_and_is_off_without_it():
    spin = (0, 0, 20.0)
    law = sliding_law(mu=0.5, torsion=FrictionSpring(2e3, 0.1, 0.05))
    sim = one_sphere_on_floor(law, DT, omega=spin)
    sim.step(int(1.0 / DT))
    assert abs(sim.omg[0, 2]) < 0.05
    sim = one_sphere_on_floor(sliding_law(mu=0.5), DT, omega=spin)
    sim.step(int(1.0 / DT))
    assert sim.omg[0, 2] == pytest.approx(20.0, rel=1e-6)


def test_coulomb_cap_limits_the_tangential_force():
    # a sphere dragged sideways at constant speed: friction force saturates at mu m g
    law = ContactLaw(2e4, 0.5, FrictionSpring(2e3, 0.1, 0.4), FrictionSpring(2e4, 0.5, 5.0))
    sim = one_sphere_on_floor(law, DT, velocity=(0, 0.2, 0))
    sim.step(20)
    assert sim.frc[0, 1] == pytest.approx(-0.4 * M * G, rel=0.02)
