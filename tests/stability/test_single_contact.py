"""The stable dt and the mode inertias by experiment: one sphere resting on the floor."""

import math

import numpy as np
import pytest

from engine.contact_law import ContactLaw, FrictionSpring, sphere_mass_kg
from engine.kernels import history_columns
from engine.simulation import Simulation
from engine.timestep import contact_timing
from engine.walls import Wall

RHO, R = 2000.0, 0.01
M = float(sphere_mass_kg(R, RHO))
FLOOR = [Wall("floor", 2, 0.0, +1.0)]
BIG_MU = 1e3  # the Coulomb cap never reached: the linear spring is what is tested


def resting(law: ContactLaw, dt: float, velocity=(0, 0, 0), omega=(0, 0, 0)) -> Simulation:
    z = R - M * 9.81 / law.normal_stiffness_n_m
    return Simulation(np.array([[0.5, 0.5, z]]), np.array([R]), RHO, law, FLOOR, dt,
                      velocity_m_s=np.array([velocity], float),
                      angular_velocity_rad_s=np.array([omega], float))


def measured_omega(signal: np.ndarray, dt: float) -> float:
    """Angular frequency from the mean spacing of zero crossings (one mode, zero mean)."""
    s = np.sign(signal)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    return math.pi / (np.mean(np.diff(idx)) * dt)


def trace(sim: Simulation, steps: int, getter) -> np.ndarray:
    out = np.empty(steps)
    for n in range(steps):
        sim.step(1)
        out[n] = getter(sim)
    return out


@pytest.mark.parametrize("label, law, kick, getter, omega_sq", [
    ("normal", ContactLaw(2e4), dict(velocity=(0, 0, 1e-3)),
     lambda s: s.pos[0, 2] - (R - M * 9.81 / 2e4), 2e4 / M),
    ("sliding", ContactLaw(2e4, 0, FrictionSpring(2e3, 0, BIG_MU)), dict(velocity=(0, 1e-3, 0)),
     lambda s: s.whist[0, 0, history_columns(s.k)["sliding"] + 1], 2e3 / (2 / 7 * M)),
    ("rolling", ContactLaw(2e4, 0, rolling=FrictionSpring(2e3, 0, BIG_MU)), dict(omega=(0.1, 0, 0)),
     lambda s: s.whist[0, 0, history_columns(s.k)["rolling"] + 1], 10 * 2e3 / M),
    ("torsion", ContactLaw(2e4, 0, torsion=FrictionSpring(2e3, 0, BIG_MU)), dict(omega=(0, 0, 0.1)),
     lambda s: s.whist[0, 0, history_columns(s.k)["torsion"] + 2], 10 * 2e3 / M),
])
def test_mode_frequency_matches_its_effective_inertia(label, law, kick, getter, omega_sq):
    omega = math.sqrt(omega_sq)
    dt = 2 * math.pi / omega / 400
    signal = trace(resting(law, dt, **kick), 2000, getter)
    assert measured_omega(signal, dt) == pytest.approx(omega, rel=0.01)
    mode = [m for m in contact_timing(law, None, R, RHO, max_radius_m=R).modes
            if m.name.startswith("particle-wall") and label in m.name][0]
    assert mode.omega_rad_s == pytest.approx(omega, rel=1e-9)


def grows(sim: Simulation, steps: int = 3000) -> float:
    """Largest rise of kinetic + gravitational + elastic energy, in units of M g R.

    Above the limit the contact opens once the unstable mode outgrows the static overlap,
    so the growth saturates into hopping rather than diverging: a rise of a few % of
    M g R within 3000 steps at 1.05 x the limit, against < 1e-4 at 0.97 x.
    """
    e0 = sim.kinetic_energy_j() + sim.potential_energy_j() + sim.elastic_energy_j()
    worst = 0.0
    for _ in range(steps // 50):
        sim.step(50)
        if not np.isfinite(sim.pos).all():
            return math.inf
        e = sim.kinetic_energy_j() + sim.potential_energy_j() + sim.elastic_energy_j()
        worst = max(worst, (e - e0) / (M * 9.81 * R))
    return worst


@pytest.mark.parametrize("zeta", [0.0, 0.5, 1.0, 3.0])
def test_normal_contact_is_bounded_just_below_the_limit_and_blows_up_just_above(zeta):
    k = 2e4
    law = ContactLaw(k, zeta * 2 * math.sqrt(k * M))  # zeta of the wall contact
    limit = verlet_limit = 2 * (math.sqrt(1 + zeta**2) - zeta) / math.sqrt(k / M)
    mode = [m for m in contact_timing(law, None, R, RHO, max_radius_m=R).modes
            if m.name == "particle-wall normal"][0]
    assert mode.dt_limit_s == pytest.approx(verlet_limit)
    below = grows(resting(law, 0.97 * limit, velocity=(0, 0, 1e-4)))
    above = grows(resting(law, 1.05 * limit, velocity=(0, 0, 1e-4)))
    assert below < 1e-4
    assert above > 1e-3


def test_coupled_sliding_rolling_limit_is_the_one_that_holds():
    """dt between the coupled limit and the single-spring limits: only the coupled one is right."""
    k = 2e3
    spring = FrictionSpring(k, 0.0, BIG_MU)
    law = ContactLaw(1e3, 0.0, spring, spring)  # soft normal spring: not the limiting one
    mode = [m for m in contact_timing(law, None, R, RHO, max_radius_m=R).modes
            if m.name == "particle-wall sliding+rolling"][0]
    single = 2 / math.sqrt(10 * k / M)  # rolling alone, the stiffer of the two alone
    assert mode.dt_limit_s < 0.95 * single
    kick = dict(velocity=(0, 1e-4, 0))
    below = grows(resting(law, 0.97 * mode.dt_limit_s, **kick))
    above = grows(resting(law, 1.05 * mode.dt_limit_s, **kick))
    assert below < 1e-4
    assert above > 1e-3
