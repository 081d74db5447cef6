"""The stable dt of our Verlet, by analysis: closed forms against the one-step matrix."""

import math

import numpy as np
import pytest

from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law, sphere_mass_kg
from engine.timestep import (PACKING_SAFETY, TimeStepTooLarge, check_time_step, contact_timing,
                             linear_stable_dt_s, reference_time_s, step_matrix, tangential_system,
                             torsion_inertia_over_lever_sq, verlet_damped_limit_s)

RHO, R = 2000.0, 0.01
M = float(sphere_mass_kg(R, RHO))


@pytest.mark.parametrize("zeta", [0.0, 0.1, 0.5, 1.0, 2.0, 10.0])
def test_matrix_limit_matches_the_jury_closed_form(zeta):
    w = 1500.0
    dt = linear_stable_dt_s(np.array([1.0]), np.array([[w * w]]), np.array([[2 * zeta * w]]))
    assert dt == pytest.approx(2 * (math.sqrt(1 + zeta**2) - zeta) / w, rel=1e-5)


def test_one_step_matrix_has_the_hand_derived_trace_and_determinant():
    w, zeta, dt = 1000.0, 0.3, 1e-3
    a = step_matrix(np.array([1.0]), np.array([[w * w]]), np.array([[2 * zeta * w]]), dt)
    assert np.trace(a) == pytest.approx(2 - (w * dt) ** 2 - 2 * zeta * w * dt)
    assert np.linalg.det(a) == pytest.approx(1 - 2 * zeta * w * dt)


def test_heavily_over_damped_limit_is_two_m_over_gamma():
    k, m, gamma = 2e4, 1e-3, 400.0  # zeta ~ 44.7
    w = math.sqrt(k / m)
    assert verlet_damped_limit_s(w, gamma / (2 * math.sqrt(k * m))) == pytest.approx(2 * m / gamma, rel=1e-3)


def _top_omega_sq(inv_mass, k):
    s = np.sqrt(inv_mass)
    return float(np.max(np.linalg.eigvalsh(s[:, None] * k * s[None, :])))


def test_sliding_alone_reduces_to_two_sevenths_of_m_eff():
    k = 2e3
    for r_j in (None, R, 3 * R):  # wall, equal sphere, larger sphere
        inv_m, kk, _ = tangential_system(FrictionSpring(k, 0, 1), FrictionSpring(), R, r_j, RHO)
        m_eff = M if r_j is None else M * float(sphere_mass_kg(r_j, RHO)) / (M + float(sphere_mass_kg(r_j, RHO)))
        assert _top_omega_sq(inv_m, kk) == pytest.approx(k / (2 / 7 * m_eff), rel=1e-9)


def test_rolling_alone_inertia_on_a_wall_and_between_equal_spheres():
    k = 2e3
    inv_m, kk, _ = tangential_system(FrictionSpring(), FrictionSpring(k, 0, 1), R, None, RHO)
    assert _top_omega_sq(inv_m, kk) == pytest.approx(10 * k / M)  # d = 2r, I = 0.4 m r^2
    inv_m, kk, _ = tangential_system(FrictionSpring(), FrictionSpring(k, 0, 1), R, R, RHO)
    assert _top_omega_sq(inv_m, kk) == pytest.approx(5 * k / M)  # d = r, I_eff = I/2


def test_small_sphere_on_a_big_one_spins_against_a_nearly_fixed_partner():
    # torsion: I_eff/d_eff^2 -> the wall value m/10 as the partner grows (0.2 m for equal)
    assert torsion_inertia_over_lever_sq(R, R, RHO) == pytest.approx(0.2 * M)
    assert torsion_inertia_over_lever_sq(R, 1e3 * R, RHO) == pytest.approx(0.1 * M, rel=1e-2)


def test_sliding_and_rolling_together_are_stiffer_than_either():
    # wall, k_t = k_r = k: M = diag(m, 0.4 m) on (x, r theta), K = k [[1, -1], [-1, 5]]:
    # omega^2 = (13.5 + sqrt(13.5^2 - 40)) / 2 k/m, by hand
    k = 2e3
    inv_m, kk, _ = tangential_system(FrictionSpring(k, 0, 1), FrictionSpring(k, 0, 1), R, None, RHO)
    expected = (13.5 + math.sqrt(13.5**2 - 40)) / 2 * k / M
    assert _top_omega_sq(inv_m, kk) == pytest.approx(expected)
    assert expected > 10 * k / M


def test_over_damped_reference_time_is_the_undamped_half_period():
    m_eff = 0.5 * M
    k = 2e4
    gamma = 4 * math.sqrt(k * m_eff)  # zeta = 2
    assert reference_time_s(k, gamma, m_eff) == pytest.approx(math.pi / math.sqrt(k / m_eff))
    law = ContactLaw(k, gamma)
    timing = contact_timing(law, None, R, RHO, max_radius_m=R)
    assert math.isinf(timing.collision_time_s) and timing.restitution == 0.0
    check_time_step(timing.reference_time_s / 50, timing)  # the default fraction runs at zeta = 2


@pytest.mark.parametrize("zeta, accepted", [(0.03, True), (0.9, True), (0.995, False), (3.0, True),
                                            (10.0, False)])
def test_default_fraction_window(zeta, accepted):
    """t_c/50 is refused where t_c diverges (zeta -> 1-) and where damping rules (zeta >~ 6)."""
    k, m_eff = 2e4, 0.5 * M
    law = ContactLaw(k, zeta * 2 * math.sqrt(k * m_eff))
    timing = contact_timing(law, None, R, RHO, has_walls=False, max_radius_m=R)  # pairs only
    dt = timing.reference_time_s / 50
    if accepted:
        check_time_step(dt, timing)
    else:
        with pytest.raises(TimeStepTooLarge) as err:
            check_time_step(dt, timing)
        assert "particle-particle normal" in str(err.value)
        check_time_step(err.value.max_dt_s, timing)  # the dt it names is accepted


def test_refusal_names_the_limiting_mode_and_the_largest_dt():
    law = ContactLaw(2e3, 0.0, FrictionSpring(4e4, 0.0, 0.5))  # sliding spring 20x stiffer
    timing = contact_timing(law, None, R, RHO, max_radius_m=R)
    assert "sliding" in timing.limiting_mode.name
    with pytest.raises(TimeStepTooLarge) as err:
        check_time_step(timing.stable_dt_s, timing)
    assert err.value.max_dt_s == pytest.approx(PACKING_SAFETY * timing.stable_dt_s)
    assert "sliding" in str(err.value) and f"{err.value.max_dt_s:.4g}" in str(err.value)


def test_seed_defaults_are_far_inside_the_limit():
    for r_min, r_max in ((0.01, 0.01), (0.005, 0.02)):
        timing = contact_timing(seed_table1_law(), None, r_min, RHO, max_radius_m=r_max)
        assert timing.reference_time_s / 50 < 0.1 * timing.stable_dt_s
