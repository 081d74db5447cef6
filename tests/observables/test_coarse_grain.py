"""Coarse-grained fields against the Gaussian kernel's closed forms."""

import math

import numpy as np
import pytest

from engine.observables.coarse_grain import default_grid, gaussian_fields

W = 0.01  # kernel width
WIDTH = 0.15


def trapezoid_integral(field, y, z):
    return np.trapezoid(np.trapezoid(field, y, axis=1), z)


def random_particles(n, rng, y_range=(0.05, 0.35), z_range=(0.05, 0.15)):
    pos = np.column_stack([rng.uniform(0, WIDTH, n), rng.uniform(*y_range, n), rng.uniform(*z_range, n)])
    return pos, rng.uniform(0.001, 0.01, n)


def test_default_grid_spans_the_channel():
    y, z = default_grid(2.15, 0.35, 0.01)
    assert (y[0], y[-1], z[0], z[-1]) == (0.0, 2.15, 0.0, 0.35)
    assert (y.size, z.size) == (216, 36)
    y, z = default_grid(1.0, 0.3, 0.3)
    assert y.size == 5 and np.diff(y).max() <= 0.3


def test_uniform_velocity_is_recovered_exactly():
    rng = np.random.default_rng(0)
    pos, m = random_particles(300, rng)
    vel = np.tile([0.3, 1.25, -0.7], (300, 1))
    y, z = default_grid(0.4, 0.2, W / 2)
    f = gaussian_fields(pos, vel, m, y, z, WIDTH, W)
    dense = f.density_kg_m3 > 1e-3 * f.density_kg_m3.max()
    assert dense.sum() > 100
    np.testing.assert_allclose(f.vy_m_s[dense], 1.25, rtol=1e-12)
    np.testing.assert_allclose(f.vz_m_s[dense], -0.7, rtol=1e-12)
    assert np.all(np.isnan(f.vy_m_s[f.density_kg_m3 <= 1e-6]))


@pytest.mark.parametrize("spacing", [W / 2, W / 3])
def test_density_integrates_to_the_total_mass_even_at_the_floor(spacing):
    rng = np.random.default_rng(1)
    pos, m = random_particles(200, rng, y_range=(0.0, 0.4), z_range=(0.0, 0.2))  # some on the edges
    y, z = default_grid(0.4, 0.2, spacing)
    f = gaussian_fields(pos, np.zeros_like(pos), m, y, z, WIDTH, W)
    assert trapezoid_integral(f.density_kg_m3, y, z) * WIDTH == pytest.approx(m.sum(), rel=1e-12)


def test_single_particle_peak_value_and_gaussian_shape():
    h = W / 4
    y, z = np.arange(81) * h, np.arange(61) * h
    pos = np.array([[0.02, y[40], z[30]]])
    c = 3.05  # not a whole number of nodes, so the cut-off is not decided by round-off
    f = gaussian_fields(pos, np.zeros((1, 3)), np.array([2.0]), y, z, WIDTH, W, cutoff_multiple=c)
    rho = f.density_kg_m3
    assert np.unravel_index(np.argmax(rho), rho.shape) == (30, 40)
    # continuous value: m / (width * 2 pi w^2 * erf(c / sqrt 2)^2), the 2D kernel cut off at c w
    analytic = 2.0 / (WIDTH * 2 * math.pi * W**2 * math.erf(c / math.sqrt(2)) ** 2)
    assert rho[30, 40] == pytest.approx(analytic, rel=5e-3)
    # the shape is a Gaussian of width w: one w away along y (4 nodes) and on the diagonal
    assert rho[30, 44] / rho[30, 40] == pytest.approx(math.exp(-0.5), rel=1e-12)
    assert rho[34, 36] / rho[30, 40] == pytest.approx(math.exp(-1.0), rel=1e-12)
    # cut off at 3.05 w = 12.2 nodes, square
    assert rho[30, 52] > 0 and rho[30, 53] == 0 and rho[42, 52] > 0 and rho[43, 40] == 0


def test_width_average_does_not_depend_on_x():
    y, z = default_grid(0.2, 0.1, W / 2)
    one = gaussian_fields(np.array([[0.001, 0.1, 0.05]]), np.zeros((1, 3)), np.ones(1), y, z, WIDTH, W)
    two = gaussian_fields(np.array([[0.140, 0.1, 0.05]]), np.zeros((1, 3)), np.ones(1), y, z, WIDTH, W)
    np.testing.assert_array_equal(one.density_kg_m3, two.density_kg_m3)


def test_velocity_is_mass_weighted_between_two_particles():
    h = W / 2
    y, z = np.arange(61) * h, np.arange(41) * h
    # equal masses placed as mirror images about node 30 see the same nodes (mirrored),
    # so the middle node weighs both equally
    pos = np.array([[0.05, 28.3 * h, z[20]], [0.05, 31.7 * h, z[20]]])
    vel = np.array([[0.0, 1.0, 0.0], [0.0, 3.0, -2.0]])
    f = gaussian_fields(pos, vel, np.array([1.0, 1.0]), y, z, WIDTH, W)
    assert f.vy_m_s[20, 30] == pytest.approx(2.0, rel=1e-12)
    assert f.vz_m_s[20, 30] == pytest.approx(-1.0, rel=1e-12)
    # a heavier particle pulls the velocity toward its own: (3 * 1 + 1 * 3) / 4
    f = gaussian_fields(pos, vel, np.array([3.0, 1.0]), y, z, WIDTH, W)
    assert f.vy_m_s[20, 30] == pytest.approx(1.5, rel=1e-12)


def test_particles_outside_the_grid_are_not_deposited():
    y, z = default_grid(0.2, 0.1, W / 2)
    f = gaussian_fields(np.array([[0.05, 0.5, 0.05]]), np.zeros((1, 3)), np.ones(1), y, z, WIDTH, W)
    assert np.all(f.density_kg_m3 == 0) and np.all(np.isnan(f.vy_m_s))
