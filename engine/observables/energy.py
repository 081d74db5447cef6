"""Kinetic and gravitational potential energy of a particle snapshot."""

from __future__ import annotations

import numpy as np


def kinetic_energy_j(
    mass_kg: np.ndarray,
    velocity_m_s: np.ndarray,
    inertia_kg_m2: np.ndarray,
    angular_velocity_rad_s: np.ndarray,
) -> float:
    """Translational plus rotational: sum 1/2 m |v|^2 + 1/2 I |omega|^2 (scalar I, spheres)."""
    m = np.asarray(mass_kg, dtype=np.float64)
    inertia = np.asarray(inertia_kg_m2, dtype=np.float64)
    v2 = np.sum(np.square(velocity_m_s), axis=1)
    w2 = np.sum(np.square(angular_velocity_rad_s), axis=1)
    return float(0.5 * (np.dot(m, v2) + np.dot(inertia, w2)))


def potential_energy_j(mass_kg: np.ndarray, z_m: np.ndarray, gravity_m_s2: float) -> float:
    """sum m g z, with z the height above the floor and g the magnitude of gravity."""
    m = np.asarray(mass_kg, dtype=np.float64)
    return float(gravity_m_s2 * np.dot(m, np.asarray(z_m, dtype=np.float64)))


def sphere_inertia_kg_m2(mass_kg: np.ndarray, radius_m: np.ndarray) -> np.ndarray:
    """Moment of inertia of solid spheres, 2/5 m r^2."""
    return 0.4 * np.asarray(mass_kg, dtype=np.float64) * np.square(radius_m)
