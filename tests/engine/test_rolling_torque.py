"""Rolling resistance as a constant directional torque (EDEM's type A) under Hertz-Mindlin:
tau_i = -mu_r R_i |F_n| w_t/|w_t| with R_i each grain's lever (its centre's distance to the
contact point), limited near rest to a fraction of what stops w_t in one step
(engine/kernels/template/forces.py directional_rolling_torque).

Against closed forms: a sphere rolling without slip on a floor under a constant resisting
couple M = mu_r R m g decelerates at a = M R / I_contact = 5/7 mu_r g (I_contact = 7/5 m R^2)
and stops after v0^2 / (2a); once stopped it stays at rest (the bare model's torque flips
sign each step near rest). The torque is a couple (no force), so two grains' total angular
momentum is conserved; the variant compiles no rolling spring and no history for it."""

import math

import numpy as np
import pytest

from engine.contact.hertz_mindlin import HertzMindlinLaw
from engine.contact.linear import FrictionSpring
from engine.kernels import Features, features_of, load_variant
from engine.simulation import Simulation
from engine.walls import Wall

RHO, R, G = 2500.0, 0.005, 9.81
E, NU = 1.0e7, 0.3
MU_R = 0.1
M = 4 / 3 * math.pi * R**3 * RHO


def law(mu_r=MU_R, sliding=0.8):
    return HertzMindlinLaw.of_materials(E, NU, E, NU, restitution=0.5, sliding_friction=sliding,
                                        rolling_torque_friction=mu_r)


def dt_s():
    return law().impact(R, RHO, 0.5, wall=True).duration_s / 50


def rolling_on_floor(v0, the_law=None):
    """A sphere at its static Hertz overlap, rolling without slip along +y."""
    the_law = the_law or law()
    overlap = (3 * M * G / (4 * the_law.effective_modulus_pa * math.sqrt(R))) ** (2 / 3)
    return Simulation(np.array([[0.5, 0.5, R - overlap]]), np.array([R]), RHO, the_law,
                      [Wall("floor", 2, 0.0, +1.0)], dt_s(),
                      velocity_m_s=np.array([[0.0, v0, 0.0]]), angular_velocity_rad_s=np.array([[-v0 / R, 0, 0]]))


def test_a_rolling_sphere_decelerates_at_five_sevenths_mu_r_g_and_stops_where_the_formula_says():
    v0 = 0.05
    a = 5 / 7 * MU_R * G
    sim = rolling_on_floor(v0)
    dt = sim.dt_s
    t_half = 0.5 * v0 / a
    sim.step(round(t_half / dt))
    assert sim.vel[0, 1] == pytest.approx(v0 - a * t_half, rel=0.02)
    assert -sim.omg[0, 0] * R == pytest.approx(sim.vel[0, 1], rel=0.01)  # still rolling, no slip
    sim.step(round(t_half / dt) + round(0.05 / dt))
    assert abs(sim.vel[0, 1]) < 1e-3 * v0
    assert sim.pos[0, 1] - 0.5 == pytest.approx(v0**2 / (2 * a), rel=0.02)


def test_a_stopped_sphere_stays_at_rest_without_chatter():
    sim = rolling_on_floor(0.02)
    sim.step(round((0.02 / (5 / 7 * MU_R * G) + 0.02) / sim.dt_s))
    spins, speeds = [], []
    for _ in range(200):
        sim.step(1)
        spins.append(abs(sim.omg[0, 0]))
        speeds.append(abs(sim.vel[0, 1]))
    # the bare model flips the full torque's one-step impulse, tau dt / I, every step
    flip = MU_R * R * M * G * sim.dt_s / (0.4 * M * R**2)
    assert max(spins) < 0.1 * flip
    assert max(speeds) < 0.1 * flip * R


def test_without_the_torque_the_sphere_keeps_rolling():
    sim = rolling_on_floor(0.05, law(mu_r=0.0))
    sim.step(round(0.2 / sim.dt_s))
    assert sim.vel[0, 1] == pytest.approx(0.05, rel=1e-3)


def test_two_grains_conserve_angular_momentum_and_their_relative_spin_decays():
    """Two grains pressed together by gravity-free initial overlap drift, spinning against
    each other about an axis in the contact plane: the couple slows the relative spin and
    leaves the total angular momentum (spins and orbit) as it was."""
    the_law = law(sliding=0.0)
    overlap = 1e-3 * R
    pos = np.array([[0.0, 0.0, 0.0], [2 * R - overlap, 0.0, 0.0]])
    omg = np.array([[0.0, 0.0, 30.0], [0.0, 0.0, -30.0]])
    sim = Simulation(pos, np.array([R, R]), RHO, the_law, [], dt_s(), gravity_m_s2=0.0,
                     velocity_m_s=np.array([[0.001, 0.0, 0.0], [-0.001, 0.0, 0.0]]), angular_velocity_rad_s=omg)
    inertia = 0.4 * M * R**2

    def angular_momentum():
        orbit = np.cross(sim.pos, M * sim.vel).sum(axis=0)
        return orbit + inertia * sim.omg.sum(axis=0)

    before = angular_momentum()
    sim.step(50)
    assert sim.omg[0, 2] - sim.omg[1, 2] < 60.0 * 0.999  # the couple acted
    np.testing.assert_allclose(angular_momentum(), before, atol=1e-12 * inertia * 30.0)
    np.testing.assert_allclose(sim.omg[:, 2].sum(), 0.0, atol=1e-9)


def test_the_variant_compiles_the_torque_and_no_rolling_spring():
    features = features_of(law(), None)
    assert features.rolling_torque and not features.rolling and features.tag == "hertz_mindlin_SA-"
    assert features.history_width == 3  # the sliding spring only
    k = load_variant(features)
    assert k.ROLLING_TORQUE and not k.ROLLING and k.HISTORY_WIDTH == 3 and k.TORQUES
    frictionless = features_of(law(sliding=0.0), None)
    assert frictionless.history_width == 0 and load_variant(frictionless).TORQUES


def test_the_torque_against_its_formula():
    """directional_rolling_torque (per unit lever) called on its own: opposite the tangential
    relative spin, mu_r |F_n| when the spin is fast, the viscous limit when it is slow,
    nothing at none."""
    k = load_variant(features_of(law(), None))
    c = law().constants()
    r_eff, m_eff, fn, dt = R / 2, M / 2, 0.3, 1e-5
    n = np.array([1.0, 0.0, 0.0])
    fast = np.array([5.0, 40.0, -30.0])  # the normal part (5) does not count
    t = np.array(k.directional_rolling_torque(c, r_eff, m_eff, *n, *fast, fn, dt))
    wt = fast - fast.dot(n) * n
    np.testing.assert_allclose(t, -MU_R * fn * wt / np.linalg.norm(wt), rtol=1e-12)
    slow = np.array([0.0, 1e-6, 0.0])
    t = np.array(k.directional_rolling_torque(c, r_eff, m_eff, *n, *slow, fn, dt))
    np.testing.assert_allclose(t, -k.STOP_FRACTION * 0.4 * m_eff * r_eff * slow / dt, rtol=1e-12)
    assert k.directional_rolling_torque(c, r_eff, m_eff, *n, 0.0, 0.0, 0.0, fn, dt) == (0.0, 0.0, 0.0)


def test_one_rolling_model_a_variant():
    with pytest.raises(ValueError, match="one rolling model"):
        Features(True, True, False, rolling_torque=True)
    with pytest.raises(ValueError, match="not both"):
        HertzMindlinLaw.of_materials(E, NU, E, NU, restitution=0.5, sliding_friction=0.5,
                                     rolling=FrictionSpring(2e3, 0.1, 0.05), rolling_torque_friction=0.1)


def test_grains_at_rest_get_no_torque_and_no_nan():
    """A packed heap at rest (no spin anywhere): the torque's |w_t| is 0 in every pair, vector
    lanes included, and on every wall. Under the kernels' approximate functions sqrt(0) can be
    formed as 0 x rsqrt(0) = nan: every torque came out nan before the square root was kept
    off zero."""
    from engine.walls import channel_walls

    n = 6
    spacing = 2 * R * 0.999  # neighbours overlap by 0.1% of a diameter
    grid = np.array([(x, y, z) for z in range(3) for y in range(n) for x in range(n)], float)
    pos = (grid + 0.5) * spacing
    box = n * spacing
    sim = Simulation(pos, np.full(len(pos), R), RHO, law(), channel_walls(box, box, box), dt_s())
    assert sim.k.ROLLING_TORQUE and sim.nb_start[-1] > len(pos)  # pairs: the vectorised path
    assert np.isfinite(sim.trq).all() and not sim.trq.any()
    sim.step(200)
    assert np.isfinite(sim.pos).all() and np.isfinite(sim.omg).all() and np.isfinite(sim.trq).all()
