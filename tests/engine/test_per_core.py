"""The per-core changes of issue 9 section 4 leave the physics bitwise as it was: the
half-stencil cell list builds the same list as brute force (also on a coarsened grid), and
the fused kick-kick-drift pass between two steps of one call gives the trajectory of the
separate passes (one step per call never fuses)."""

import numpy as np

from engine.contact_law import seed_table1_law
from engine.kernels import Features, load_variant
from engine.simulation import Simulation
from engine.walls import channel_walls

from .test_neighbours import brute_pairs

K = load_variant(Features(True, True, True))


def listed(start, nb, n):
    return {(i, int(nb[p])) for i in range(n) for p in range(start[i], start[i + 1])}


def test_cell_list_on_a_coarsened_grid_and_in_empty_space_matches_brute_force():
    rng = np.random.default_rng(5)
    n = 400
    rad = 0.003 * (1.0 + rng.random(n))
    pos = rng.random((n, 3)) * 0.12
    pos[7] = [40.0, -3.0, 9.0]  # a particle flown far away: the grid coarsens to fit memory
    pos[8] = pos[7] + [0.004, 0.0, 0.0]  # with a neighbour out there
    start = np.zeros(n + 1, dtype=np.int64)
    nb = np.zeros(60 * n, dtype=np.int64)
    count = K.build_pairs(pos, rad, 0.001, start, nb)
    assert count == start[n] > 0
    assert listed(start, nb, n) == brute_pairs(pos, rad, 0.001)
    assert (7, 8) in listed(start, nb, n)
    for i in range(n):
        assert np.all(np.diff(nb[start[i]:start[i + 1]]) > 0)


def sheared_heap(threaded):
    rng = np.random.default_rng(11)
    g = np.stack(np.meshgrid(np.arange(6), np.arange(6), np.arange(5), indexing="ij"), -1).reshape(-1, 3)
    pos = 0.0202 * g + 0.0102 + 0.0005 * rng.random(g.shape)
    return Simulation(pos, np.full(len(pos), 0.01), 2000.0, seed_table1_law(),
                      channel_walls(0.3, 0.13, None), 2e-5, velocity_m_s=rng.normal(0, 0.3, g.shape),
                      angular_velocity_rad_s=rng.normal(0, 10.0, g.shape), skin_m=5e-4,
                      threads=1, threaded=threaded)


def test_fused_passes_give_the_trajectory_of_one_step_per_call():
    for threaded in (False, True):
        fused, single = sheared_heap(threaded), sheared_heap(threaded)
        fused.step(400)
        for _ in range(400):
            single.step(1)
        assert fused.rebuilds == single.rebuilds > 3
        for name in ("pos", "vel", "omg", "frc", "trq", "whist", "wflag", "stats"):
            assert np.array_equal(getattr(fused, name), getattr(single, name)), name
        m = fused.nb_start[-1]
        assert np.array_equal(fused.hist[:m], single.hist[:m])
