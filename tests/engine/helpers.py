"""Small builders shared by the engine tests."""

from __future__ import annotations

import numpy as np

from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law
from engine.simulation import Simulation
from engine.walls import Wall

RHO = 2000.0
R = 0.01
FLOOR = [Wall("floor", 2, 0.0, +1.0)]


def elastic_law(kn: float = 2e4) -> ContactLaw:
    return ContactLaw(kn, 0.0)


def sliding_law(mu: float = 0.5, kt: float = 2e3, gt: float = 0.1, **rolling_torsion) -> ContactLaw:
    base = seed_table1_law()
    return ContactLaw(base.normal_stiffness_n_m, base.normal_damping_n_s_m,
                      FrictionSpring(kt, gt, mu), rolling_torsion.get("rolling", FrictionSpring()),
                      rolling_torsion.get("torsion", FrictionSpring()))


def one_sphere_on_floor(law: ContactLaw, dt_s: float, *, velocity=(0, 0, 0), omega=(0, 0, 0),
                        gravity_vector=None, settle_overlap: bool = True) -> Simulation:
    """A sphere resting at its static overlap on the floor."""
    m = 4 / 3 * np.pi * R**3 * RHO
    z = R - (m * 9.81 / law.normal_stiffness_n_m if settle_overlap else 0.0)
    return Simulation(np.array([[0.5, 0.5, z]]), np.array([R]), RHO, law, FLOOR, dt_s,
                      velocity_m_s=np.array([velocity], float), angular_velocity_rad_s=np.array([omega], float),
                      gravity_vector_m_s2=gravity_vector)
