"""engine/contact/hertz_mindlin.py against closed forms: each scalar kernel function (called
directly, on a law's constants() vector), the set-up formulas (E*, G*, beta, the Rayleigh
time) against numbers worked by hand, and two balances of a whole impact on the engine:
kinetic energy of an undamped frictionless impact, momentum of a damped, frictional one."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from engine.contact import hertz_mindlin as hm
from engine.contact.hertz_mindlin import HertzMindlinLaw
from engine.contact.linear import FrictionSpring
from engine.simulation import Simulation
from engine.verification.analytic import hertz_elastic_impact

# glass and an aluminium alloy (Chung & Ooi 2011's Tests 1 and 2)
E1, NU1, E2, NU2 = 4.8e10, 0.20, 7.0e10, 0.33
# by hand: (1 - 0.2^2) / 4.8e10 = 0.96 / 4.8e10 = 2.0e-11; (1 - 0.33^2) = 0.8911
E_STAR_HAND = 1.0 / (2.0e-11 + 0.8911 / 7.0e10)
# G1 = 4.8e10 / (2 * 1.2) = 2.0e10, G2 = 7.0e10 / (2 * 1.33) = 7.0e10 / 2.66
G_STAR_HAND = 1.0 / (1.8 / 2.0e10 + 1.67 / (7.0e10 / 2.66))
R_STAR, M_STAR = 0.005 * 0.01 / 0.015, 0.004  # an unequal pair's R* (m) and some m* (kg)


@pytest.fixture(scope="module")
def law():
    return HertzMindlinLaw.of_materials(E1, NU1, E2, NU2, restitution=0.5, sliding_friction=0.3,
                                        rolling=FrictionSpring(1.5, 0.02, 0.1), torsion=FrictionSpring(2.5, 0.03, 0.05))


@pytest.fixture(scope="module")
def c(law):
    return law.constants()


# -- set-up formulas ---------------------------------------------------------------------


def test_effective_moduli_against_hand_computation(law):
    assert hm.effective_modulus_pa(E1, NU1, E2, NU2) == pytest.approx(E_STAR_HAND, rel=1e-14)
    assert hm.effective_shear_modulus_pa(E1, NU1, E2, NU2) == pytest.approx(G_STAR_HAND, rel=1e-14)
    assert E_STAR_HAND == pytest.approx(3.0553e10, rel=1e-4)  # the hand value, to the digits worked
    assert G_STAR_HAND == pytest.approx(6.5164e9, rel=1e-4)  # 1 / (9.0e-11 + 6.346e-11)
    assert law.effective_modulus_pa == hm.effective_modulus_pa(E1, NU1, E2, NU2)
    assert law.effective_shear_modulus_pa == hm.effective_shear_modulus_pa(E1, NU1, E2, NU2)
    assert hm.shear_modulus_pa(E1, NU1) == pytest.approx(2.0e10, rel=1e-15)


def test_identical_materials_and_a_rigid_wall():
    """Two of one material: E* = E / (2 (1 - nu^2)), G* = G / (2 (2 - nu)); against a rigid
    wall (E = inf) the sphere's alone, E / (1 - nu^2) and G / (2 - nu)."""
    g = E1 / (2.0 * (1.0 + NU1))
    assert hm.effective_modulus_pa(E1, NU1, E1, NU1) == pytest.approx(E1 / (2.0 * (1.0 - NU1**2)), rel=1e-15)
    assert hm.effective_shear_modulus_pa(E1, NU1, E1, NU1) == pytest.approx(g / (2.0 * (2.0 - NU1)), rel=1e-15)
    assert hm.effective_modulus_pa(E1, NU1, math.inf, 0.0) == pytest.approx(E1 / (1.0 - NU1**2), rel=1e-15)
    assert hm.effective_shear_modulus_pa(E1, NU1, math.inf, 0.0) == pytest.approx(g / (2.0 - NU1), rel=1e-15)


def test_damping_beta():
    assert hm.damping_beta(1.0) == 0.0
    log_half = math.log(0.5)
    assert hm.damping_beta(0.5) == pytest.approx(log_half / math.sqrt(log_half**2 + math.pi**2), rel=1e-15)
    assert hm.damping_beta(0.5) == pytest.approx(-0.2154, abs=1e-4)  # -0.693 / sqrt(0.480 + 9.870)
    assert -1.0 < hm.damping_beta(1e-6) < hm.damping_beta(0.1) < hm.damping_beta(0.9) < 0.0


def test_constants_vector(law, c):
    assert c[hm.ES] == law.effective_modulus_pa and c[hm.GS] == law.effective_shear_modulus_pa
    assert c[hm.DAMP] == pytest.approx(2.0 * math.sqrt(5.0 / 6.0) * -hm.damping_beta(0.5), rel=1e-15)
    assert c[hm.DAMP] > 0.0 and c[hm.MUT] == 0.3
    assert HertzMindlinLaw.of_materials(E1, NU1, E2, NU2, restitution=1.0, sliding_friction=0.0).constants()[hm.DAMP] == 0.0
    assert (c[hm.KR], c[hm.GR], c[hm.MUR], c[hm.IKR]) == (1.5, 0.02, 0.1, 1.0 / 1.5)
    assert (c[hm.KO], c[hm.GO], c[hm.MUO], c[hm.IKO]) == (2.5, 0.03, 0.05, 1.0 / 2.5)


def test_rayleigh_time_against_its_formula():
    # glass, R = 1 cm: G = 2.0e10 Pa; pi R sqrt(rho / G) / (0.1631 nu + 0.8766)
    by_hand = math.pi * 0.01 * math.sqrt(2800.0 / 2.0e10) / (0.1631 * 0.2 + 0.8766)
    assert hm.rayleigh_time_s(0.01, 2800.0, E1, NU1) == pytest.approx(by_hand, rel=1e-14)
    assert by_hand == pytest.approx(1.2928e-5, rel=1e-4)  # 3.1416e-2 * 3.7417e-4 / 0.9092


def test_max_overlap_matches_the_analytic_reference(law):
    for radius, rho, v, wall in ((0.01, 2800.0, 1.0, False), (0.002, 2500.0, 0.1, True)):
        impact = law.impact(radius, rho, v, wall=wall)
        m = 4.0 / 3.0 * math.pi * radius**3 * rho
        assert (impact.effective_radius_m, impact.effective_mass_kg) == pytest.approx(
            (radius, m) if wall else (0.5 * radius, 0.5 * m), rel=1e-14)
        e_star, r, m_star = law.effective_modulus_pa, impact.effective_radius_m, impact.effective_mass_kg
        assert impact.max_overlap_m == pytest.approx(
            (15.0 * m_star * v**2 / (16.0 * e_star * math.sqrt(r))) ** 0.4, rel=1e-14)
        assert impact.duration_s == hertz_elastic_impact(e_star, r, m_star, v)["contact_duration_s"]
        # linearised at that overlap: the tangent stiffness S_n = 2 E* sqrt(R* delta_max)
        assert impact.linearised.normal_stiffness_n_m == pytest.approx(
            2.0 * e_star * math.sqrt(r * impact.max_overlap_m), rel=1e-14)


# -- the kernel's scalar functions ---------------------------------------------------------


@pytest.mark.parametrize("delta", [1e-8, 3e-6, 2e-4])
def test_normal_force_elastic_part(c, delta):
    f, a = hm.normal_force(c, delta, 0.0, R_STAR, M_STAR)
    assert a == pytest.approx(math.sqrt(R_STAR * delta), rel=1e-15)
    assert f == pytest.approx(4.0 / 3.0 * E_STAR_HAND * math.sqrt(R_STAR) * delta**1.5, rel=1e-13)
    assert hm.elastic_normal_force(c, delta, R_STAR) == pytest.approx(f, rel=1e-15)
    assert hm.contact_scale(c, delta, R_STAR) == a


@pytest.mark.parametrize("vn", [-2.0, -0.1, 0.5])
def test_normal_force_dashpot(c, vn):
    """F(v_n) - F(0) = 2 sqrt(5/6) beta sqrt(S_n m*) v_n, S_n = 2 E* sqrt(R* delta): it
    opposes the relative normal velocity (v_n < 0 approaching: more repulsion)."""
    delta = 3e-6
    s_n = 2.0 * E_STAR_HAND * math.sqrt(R_STAR * delta)
    expected = 2.0 * math.sqrt(5.0 / 6.0) * hm.damping_beta(0.5) * math.sqrt(s_n * M_STAR) * vn
    dashpot = hm.normal_force(c, delta, vn, R_STAR, M_STAR)[0] - hm.normal_force(c, delta, 0.0, R_STAR, M_STAR)[0]
    assert dashpot == pytest.approx(expected, rel=1e-9)
    assert dashpot * vn < 0.0


@pytest.mark.parametrize("delta", [1e-7, 5e-5])
def test_normal_energy_is_the_integral_of_the_elastic_force(c, delta):
    work, _ = quad(lambda d: hm.elastic_normal_force(c, d, R_STAR), 0.0, delta, epsabs=0.0, epsrel=1e-13)
    assert hm.normal_energy(c, delta, R_STAR) == pytest.approx(work, rel=1e-11)
    assert hm.normal_energy(c, delta, R_STAR) == pytest.approx(
        8.0 / 15.0 * E_STAR_HAND * math.sqrt(R_STAR) * delta**2.5, rel=1e-13)


def test_sliding_constants(c):
    a = math.sqrt(R_STAR * 3e-6)
    k, g, mu, inv_k = hm.sliding_constants(c, a, M_STAR)
    assert k == pytest.approx(8.0 * G_STAR_HAND * a, rel=1e-14)
    assert g == pytest.approx(-2.0 * math.sqrt(5.0 / 6.0) * hm.damping_beta(0.5) * math.sqrt(k * M_STAR), rel=1e-14)
    assert mu == 0.3 and inv_k == pytest.approx(1.0 / k, rel=1e-15)


def test_rolling_and_torsion_constants_are_as_given(c):
    assert hm.rolling_constants(c, 1e-4, M_STAR) == (1.5, 0.02, 0.1, 1.0 / 1.5)
    assert hm.torsion_constants(c, 1e-4, M_STAR) == (2.5, 0.03, 0.05, 1.0 / 2.5)


def test_equivalent_linear_has_the_tangent_stiffnesses(law):
    delta = 3e-6
    a = math.sqrt(R_STAR * delta)
    lin = law.equivalent_linear(R_STAR, M_STAR, delta)
    assert lin.normal_stiffness_n_m == pytest.approx(2.0 * E_STAR_HAND * a, rel=1e-14)  # dF/d delta
    assert lin.sliding.stiffness_n_m == pytest.approx(8.0 * G_STAR_HAND * a, rel=1e-14)


# -- balances of a whole impact on the engine ---------------------------------------------------


def _pair(law, radii, speeds, dt_s, offset_m=0.0, density=2800.0):
    r = np.asarray(radii, float)
    pos = np.array([[0.0, 0.0, 0.0], [math.sqrt(r.sum()**2 - offset_m**2) + 1e-9, offset_m, 0.0]])
    vel = np.array([[speeds[0], 0.0, 0.0], [-speeds[1], 0.0, 0.0]])
    return Simulation(pos, r, density, law, [], dt_s, velocity_m_s=vel, gravity_m_s2=0.0)


def _through_contact(sim, max_steps: int) -> None:
    touched = False
    for _ in range(max_steps):
        sim.step(1)
        gap = np.linalg.norm(sim.pos[1] - sim.pos[0]) - sim.rad.sum()
        touched |= gap < 0.0
        if touched and gap > 0.0:
            return
    raise AssertionError("the contact did not end")


def test_undamped_frictionless_impact_conserves_kinetic_energy():
    law = HertzMindlinLaw.of_materials(E1, NU1, E1, NU1, restitution=1.0, sliding_friction=0.0)
    radius, speed = 0.01, 1.0
    m = 4.0 / 3.0 * math.pi * radius**3 * 2800.0
    t_c = hertz_elastic_impact(law.effective_modulus_pa, radius / 2, m / 2, 2 * speed)["contact_duration_s"]
    sim = _pair(law, (radius, radius), (speed, speed), t_c / 1000)
    before = sim.kinetic_energy_j()
    _through_contact(sim, 5000)
    assert sim.elastic_energy_j() == 0.0
    assert sim.kinetic_energy_j() == pytest.approx(before, rel=1e-6)
    assert sim.vel[1, 0] - sim.vel[0, 0] == pytest.approx(2 * speed, rel=1e-6)  # it did rebound


def test_pair_impact_conserves_momentum():
    """Unequal spheres, damped, frictional and off-centre (a tangential force and spin)."""
    law = HertzMindlinLaw.of_materials(E1, NU1, E2, NU2, restitution=0.6, sliding_friction=0.4)
    radii, speeds = (0.01, 0.006), (0.7, 1.9)
    sim = _pair(law, radii, speeds, 2e-8, offset_m=0.004)
    momentum = sim.mass @ sim.vel
    _through_contact(sim, 20000)
    assert np.abs(sim.omg).max() > 1.0  # the friction acted
    np.testing.assert_allclose(sim.mass @ sim.vel, momentum, rtol=0, atol=1e-12 * np.abs(momentum).max())
