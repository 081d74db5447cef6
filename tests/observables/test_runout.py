"""Run-out measures on hand-built particle sets."""

import numpy as np
import pytest

from engine.observables import runout as runout_module
from engine.observables.runout import (
    connected_front,
    connected_mask,
    furthest_surface,
    mass_quantile_runout,
)


def at_y(y, z=0.01):
    y = np.asarray(y, dtype=np.float64)
    return np.column_stack([np.full_like(y, 0.05), y, np.full_like(y, z)])


def test_mass_quantile_on_equal_masses():
    pos, r, m = at_y([0.4, 0.1, 0.3, 0.2]), np.full(4, 0.01), np.ones(4)
    # sorted fronts 0.11, 0.21, 0.31, 0.41 hold 1/4, 2/4, 3/4, 4/4 of the mass
    assert mass_quantile_runout(pos, r, m, 0.5) == pytest.approx(0.21)
    assert mass_quantile_runout(pos, r, m, 0.75) == pytest.approx(0.31)  # reached exactly
    assert mass_quantile_runout(pos, r, m, 0.76) == pytest.approx(0.41)
    assert mass_quantile_runout(pos, r, m) == pytest.approx(0.41)
    assert mass_quantile_runout(pos, r, m, 0.5, include_radius=False) == pytest.approx(0.2)


def test_mass_quantile_weights_by_mass():
    pos, r = at_y([0.1, 0.2, 0.3]), np.full(3, 0.01)
    m = np.array([9.0, 0.5, 0.5])  # 90% of the mass in the first particle
    assert mass_quantile_runout(pos, r, m, 0.9) == pytest.approx(0.11)
    assert mass_quantile_runout(pos, r, m, 0.95) == pytest.approx(0.21)


def test_single_particle_gives_its_front_surface():
    assert mass_quantile_runout(at_y([0.3]), np.array([0.02]), np.array([1.0])) == pytest.approx(0.32)


def test_mass_quantile_orders_by_front_surface_not_centre():
    # big grain centred behind a small one but reaching further
    pos, r, m = at_y([0.10, 0.12]), np.array([0.05, 0.01]), np.ones(2)
    assert mass_quantile_runout(pos, r, m, 0.5) == pytest.approx(0.13)
    assert mass_quantile_runout(pos, r, m, 0.5, include_radius=False) == pytest.approx(0.10)


def test_mass_quantile_rejects_bad_fraction():
    with pytest.raises(ValueError):
        mass_quantile_runout(at_y([0.1]), np.array([0.01]), np.array([1.0]), 0.0)


def test_furthest_surface():
    assert furthest_surface(at_y([0.1, 0.5, 0.45]), np.array([0.01, 0.01, 0.08])) == pytest.approx(0.53)


TOUCH = 1e-9  # "touching" up to round-off of the hand-built positions


def test_connected_front_ignores_detached_grains():
    r = 0.01
    chain = [r + 2 * r * k for k in range(5)]  # touching chain from the back wall
    pos = at_y(chain + [0.2, 0.5])  # two detached grains ahead
    radius = np.full(7, r)
    assert connected_front(pos, radius, TOUCH) == pytest.approx(chain[-1] + r)
    assert furthest_surface(pos, radius) == pytest.approx(0.51)
    assert connected_mask(pos, radius, TOUCH).tolist() == [True] * 5 + [False] * 2


def test_connected_front_tolerance_bridges_small_gaps():
    r = 0.01
    pos = at_y([r, 3 * r + 0.001, 5 * r + 0.002])  # 1 mm gaps
    radius = np.full(3, r)
    assert connected_front(pos, radius, TOUCH) == pytest.approx(2 * r)
    assert connected_front(pos, radius, 0.0011) == pytest.approx(6 * r + 0.002)


def test_connected_front_seeds_at_the_rearmost_particle_when_none_touches_the_wall():
    r = 0.01
    pos = at_y([0.30, 0.32, 0.34, 0.60])
    assert connected_front(pos, np.full(4, r), TOUCH) == pytest.approx(0.35)


def test_connected_front_includes_every_cluster_touching_the_back_wall():
    r = 0.01
    # a low cluster and a separate high one, both against the wall; the high one is longer
    pos = np.array([[0.05, r, r], [0.05, 3 * r, r],
                    [0.05, r, 0.2], [0.05, 3 * r, 0.2], [0.05, 5 * r, 0.2]])
    assert connected_front(pos, np.full(5, r), TOUCH) == pytest.approx(6 * r)


def brute_force_cluster(pos, r, tol):
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    adjacent = d <= r[:, None] + r[None, :] + tol
    back = pos[:, 1] - r
    reached = back <= tol
    reached[np.argmin(back)] = True
    while True:
        grown = reached | adjacent[reached].any(axis=0)
        if np.array_equal(grown, reached):
            return reached
        reached = grown


@pytest.mark.parametrize("cells", ["dense table", "sorted keys"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_connected_cluster_matches_brute_force_on_polydisperse_sets(seed, cells, monkeypatch):
    if cells == "sorted keys":  # as a long, sparse domain would be searched
        monkeypatch.setattr(runout_module, "DENSE_CELLS_PER_PARTICLE", -10**9)
    rng = np.random.default_rng(seed)
    n = 600
    r = rng.uniform(0.001, 0.01, n)  # size ratio 10
    pos = np.column_stack([rng.uniform(0, 0.1, n), rng.uniform(0, 0.3, n), rng.uniform(0, 0.05, n)])
    tol = 0.003
    expected = brute_force_cluster(pos, r, tol)
    assert 20 < expected.sum() < n  # a non-trivial cluster
    assert np.array_equal(connected_mask(pos, r, tol), expected)
    assert connected_front(pos, r, tol) == pytest.approx(np.max((pos[:, 1] + r)[expected]))
