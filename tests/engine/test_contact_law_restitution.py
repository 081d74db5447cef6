"""The normal law from restitution and collision time (issue 26): the inverse formulas
against the forward ones (round trips), against the seed's Table 1, and the preset's doubles."""

import math

import numpy as np
import pytest

from api_schemas.presets import TABLE1_COLLISION_TIME_S, TABLE1_RESTITUTION
from engine.contact_law import (
    ContactLaw,
    collision_time_from_stiffness_s,
    collision_time_s,
    damping_from_restitution_and_stiffness_n_s_m,
    damping_from_restitution_n_s_m,
    damping_ratio,
    normal_law_constants,
    pair_effective_mass_kg,
    reference_effective_mass_kg,
    restitution,
    stiffness_from_restitution_n_m,
)
from engine.timestep import contact_timing

SEED_M_EFF = reference_effective_mass_kg(0.01, 2000.0)  # two R = 0.01 m grains of 2000 kg/m^3

E_GRID = [0.05, 0.3, 0.5, 0.7, 0.9177, 0.99, 0.999999]
T_GRID = [1e-6, 3.3e-4, 1.438e-3, 0.2]
M_GRID = [1e-9, 5.236e-4, 4.189e-3, 13.0]


@pytest.mark.parametrize("e", E_GRID)
@pytest.mark.parametrize("t_c", T_GRID)
@pytest.mark.parametrize("m_eff", M_GRID)
def test_e_and_tc_come_back_through_the_forward_functions(e, t_c, m_eff):
    k = stiffness_from_restitution_n_m(e, t_c, m_eff)
    gamma = damping_from_restitution_n_s_m(e, t_c, m_eff)
    assert collision_time_s(k, gamma, m_eff) == pytest.approx(t_c, rel=1e-13)
    assert restitution(k, gamma, m_eff) == pytest.approx(e, rel=1e-13)
    assert damping_ratio(k, gamma, m_eff) < 1.0  # a law given as e > 0 never over-damps its reference pair


@pytest.mark.parametrize("k", [1.0, 2e4, 3.7e6, 1e10])
@pytest.mark.parametrize("zeta", [0.0, 0.01, 0.2, 0.7, 0.99])
@pytest.mark.parametrize("m_eff", M_GRID)
def test_k_and_gamma_come_back_through_the_inverse(k, zeta, m_eff):
    gamma = zeta * 2.0 * math.sqrt(k * m_eff)
    e, t_c = restitution(k, gamma, m_eff), collision_time_s(k, gamma, m_eff)
    assert 0.0 < e <= 1.0
    assert stiffness_from_restitution_n_m(e, t_c, m_eff) == pytest.approx(k, rel=1e-12)
    assert damping_from_restitution_n_s_m(e, t_c, m_eff) == pytest.approx(gamma, rel=1e-12, abs=1e-300)
    assert damping_from_restitution_and_stiffness_n_s_m(e, k, m_eff) == pytest.approx(gamma, rel=1e-12, abs=1e-300)
    assert collision_time_from_stiffness_s(e, k, m_eff) == pytest.approx(t_c, rel=1e-12)


def test_restitution_one_is_elastic():
    assert damping_from_restitution_n_s_m(1.0, 1e-3, 0.5) == 0.0
    assert stiffness_from_restitution_n_m(1.0, 1e-3, 0.5) == pytest.approx(0.5 * math.pi**2 / 1e-6, rel=1e-15)
    assert damping_from_restitution_and_stiffness_n_s_m(1.0, 2e4, 0.5) == 0.0
    assert normal_law_constants(restitution_e=1.0, stiffness_n_m=2e4, effective_mass_kg=0.5) == (2e4, 0.0)


def test_the_seeds_table_1_in_both_directions():
    # Table 1: k_n = 2e4 N/m, gamma_n = 0.5 N s/m; section 3: t_c = 1.438e-3 s and r = 0.918
    assert SEED_M_EFF == pytest.approx(8.378e-3 / 2, rel=1e-4)
    assert collision_time_s(2e4, 0.5, SEED_M_EFF) == pytest.approx(1.438e-3, rel=5e-4)
    assert restitution(2e4, 0.5, SEED_M_EFF) == pytest.approx(0.918, abs=5e-4)
    # the paper's rounded e and t_c give Table 1 back to their own 4 digits
    k, gamma = normal_law_constants(restitution_e=0.918, collision_time=1.438e-3, effective_mass_kg=SEED_M_EFF)
    assert k == pytest.approx(2e4, rel=1e-3) and gamma == pytest.approx(0.5, rel=1e-2)


def test_the_reference_mass_is_the_one_the_time_step_is_taken_on():
    """m_eff = m / 2 of the smallest grains, computed as engine.timestep does, so that a law
    given as (e, t_c) has exactly that t_c as its reference time (dt = fraction x t_c)."""
    m = 4.0 / 3.0 * math.pi * 0.01**3 * 2000.0
    assert reference_effective_mass_kg(0.01, 2000.0) == 0.5 * m
    assert reference_effective_mass_kg(0.01, 2000.0, wall=True) == m
    assert pair_effective_mass_kg(m, m) == pytest.approx(0.5 * m, rel=1e-15)
    k, gamma = normal_law_constants(restitution_e=0.6, collision_time=2e-4, effective_mass_kg=0.5 * m)
    law = ContactLaw(k, gamma)
    timing = contact_timing(law, None, 0.01, 2000.0)
    assert timing.limiting_contact == "particle-particle"
    assert timing.collision_time_s == pytest.approx(2e-4, rel=1e-14)
    assert timing.restitution == pytest.approx(0.6, rel=1e-14)


def test_raw_constants_pass_unchanged():
    k, gamma = 19999.999999999996, 0.1 + 0.2
    assert normal_law_constants(stiffness_n_m=k, damping_n_s_m=gamma) == (k, gamma)
    assert normal_law_constants(stiffness_n_m=k, damping_n_s_m=gamma, effective_mass_kg=1.0) == (k, gamma)


@pytest.mark.parametrize("kwargs", [
    {"stiffness_n_m": 2e4},
    {"restitution_e": 0.5, "collision_time": 1e-3},  # no reference mass
    {"restitution_e": 0.5, "effective_mass_kg": 1.0},  # neither t_c nor k
])
def test_incomplete_laws_are_refused(kwargs):
    with pytest.raises(ValueError):
        normal_law_constants(**kwargs)


def _neighbours(x: float, n: int) -> list[float]:
    out, up, down = [x], x, x
    for _ in range(n):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        out += [up, down]
    return out


def test_the_presets_e_and_tc_are_the_closest_doubles_to_table_1():
    """paper-mono-a1.1-restitution gives e and t_c as the forward image of Table 1 (repr-exact
    doubles). Derived back: gamma_n = 0.5 exactly, k_n one double below 2e4. No pair of doubles
    near them round-trips to both (a lattice in (k, gamma) with about one point in 10 ulp^2),
    and none comes closer than this one."""
    assert TABLE1_COLLISION_TIME_S == collision_time_s(2e4, 0.5, SEED_M_EFF)
    assert TABLE1_RESTITUTION == restitution(2e4, 0.5, SEED_M_EFF)
    k, gamma = normal_law_constants(restitution_e=TABLE1_RESTITUTION, collision_time=TABLE1_COLLISION_TIME_S,
                                    effective_mass_kg=SEED_M_EFF)
    assert gamma.hex() == (0.5).hex()
    assert k.hex() == math.nextafter(2e4, 0.0).hex() == "0x1.387ffffffffffp+14"

    def off(t, e):
        k, g = normal_law_constants(restitution_e=e, collision_time=t, effective_mass_kg=SEED_M_EFF)
        return abs(k - 2e4) / math.ulp(2e4) + abs(g - 0.5) / math.ulp(0.5)

    distances = np.array([[off(t, e) for e in _neighbours(TABLE1_RESTITUTION, 40)]
                          for t in _neighbours(TABLE1_COLLISION_TIME_S, 8)])
    assert distances.min() == 1.0 == off(TABLE1_COLLISION_TIME_S, TABLE1_RESTITUTION)
