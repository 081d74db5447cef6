"""Contact time, restitution and the stable time step against closed forms."""

import math

import pytest

from engine.contact_law import collision_time_s, damping_ratio, restitution, seed_table1_law, sphere_mass_kg
from engine.timestep import TimeStepTooLarge, check_time_step, contact_timing, verlet_damped_limit_s


def test_seed_monodisperse_values():
    timing = contact_timing(seed_table1_law(), None, 0.01, 2000.0)
    assert timing.collision_time_s == pytest.approx(1.438e-3, rel=5e-4)
    assert timing.restitution == pytest.approx(0.918, abs=5e-4)
    assert timing.limiting_contact == "particle-particle"


def test_wall_contact_of_the_seed_particle():
    m = float(sphere_mass_kg(0.01, 2000.0))
    assert m == pytest.approx(8.378e-3, rel=1e-3)
    assert collision_time_s(2e4, 0.5, m) == pytest.approx(2.034e-3, rel=5e-4)
    assert restitution(2e4, 0.5, m) == pytest.approx(0.941, abs=5e-4)


def test_polydisperse_smallest_pair_differs_from_the_seed_text():
    # reference/contact-law.md: R_min = 5e-3 m gives 5.10e-4 s and 0.784, not 3.325e-4 / 0.686
    timing = contact_timing(seed_table1_law(), None, 0.005, 2000.0)
    assert timing.collision_time_s == pytest.approx(5.10e-4, rel=2e-3)
    assert timing.restitution == pytest.approx(0.784, abs=1e-3)


def test_over_damped_contact_has_no_collision_time():
    m = 1e-3
    gamma = 3.0 * math.sqrt(2e4 * m)  # zeta = 1.5
    assert damping_ratio(2e4, gamma, m) == pytest.approx(1.5)
    assert math.isinf(collision_time_s(2e4, gamma, m))
    assert restitution(2e4, gamma, m) == 0.0


def test_verlet_limit_formula():
    assert verlet_damped_limit_s(1000.0, 0.0) == pytest.approx(2e-3)
    # heavily over-damped: 2 (sqrt(1+z^2) - z)/omega -> 1/(z omega) = 2 m/gamma
    omega, zeta = 1000.0, 100.0
    assert verlet_damped_limit_s(omega, zeta) == pytest.approx(1.0 / (zeta * omega), rel=1e-4)


def test_too_large_dt_is_refused_with_the_limiting_contact():
    timing = contact_timing(seed_table1_law(), None, 0.01, 2000.0)
    check_time_step(timing.collision_time_s / 50, timing)
    with pytest.raises(TimeStepTooLarge) as err:
        check_time_step(timing.collision_time_s, timing)
    assert "particle-particle normal" in str(err.value)
    assert err.value.max_dt_s < timing.collision_time_s
