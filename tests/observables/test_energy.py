"""Energies of hand-computed snapshots."""

import numpy as np
import pytest

from engine.observables.energy import kinetic_energy_j, potential_energy_j, sphere_inertia_kg_m2


def test_kinetic_energy_translation_plus_rotation():
    m = np.array([2.0, 1.0])
    v = np.array([[1.0, 2.0, 2.0], [0.0, 0.0, -4.0]])  # |v|^2 = 9, 16
    inertia = sphere_inertia_kg_m2(m, np.array([0.5, 1.0]))  # 0.2, 0.4
    assert inertia == pytest.approx([0.2, 0.4])
    omega = np.array([[0.0, 10.0, 0.0], [3.0, 0.0, 4.0]])  # |w|^2 = 100, 25
    expected = 0.5 * (2 * 9 + 1 * 16) + 0.5 * (0.2 * 100 + 0.4 * 25)
    assert kinetic_energy_j(m, v, inertia, omega) == pytest.approx(expected)


def test_potential_energy():
    assert potential_energy_j(np.array([2.0, 3.0]), np.array([0.5, 1.0]), 9.81) == pytest.approx(9.81 * 4.0)
