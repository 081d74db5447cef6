"""The energy guard's recoverable elastic energy: the compiled sum equals the formula, and
the stored energy the same pass gives equals the kernels' (Simulation.elastic_energy_j).

engine.guards.recoverable_elastic_energy_j is one compiled pass; the reference here is the
formula written out with numpy (pairs from the Verlet list, then each wall): normal
springs 0.5 k_n delta^2 plus each friction spring's 0.5 k |xi|^2 up to its static cap
(mu k_n delta)^2 / (2 k), over touching contacts only.
"""

import numpy as np
import pytest

from engine.column import ColumnScene, Channel, SettlingCriterion, prepare_column, run_collapse
from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law
from engine.guards import elastic_energies_j, recoverable_elastic_energy_j
from engine.kernels import history_columns
from engine.simulation import Simulation
from engine.walls import Wall


def reference(sim) -> float:
    columns = history_columns(sim.k)  # the springs stored: those of the modes compiled in

    def springs(law, delta, hist):
        kn = law.normal_stiffness_n_m
        e = 0.5 * kn * float(np.sum(delta**2))
        for mode, col in columns.items():
            spring = getattr(law, mode)
            if spring.stiffness_n_m > 0.0 and spring.active:
                stored = 0.5 * spring.stiffness_n_m * np.sum(hist[:, col:col + 3] ** 2, axis=1)
                cap = (spring.friction * kn * delta) ** 2 / (2.0 * spring.stiffness_n_m)
                e += float(np.sum(np.minimum(stored, cap)))
        return e

    m = sim.nb_start[-1]
    i = np.repeat(np.arange(sim.particle_count), np.diff(sim.nb_start))
    j = sim.nb_j[:m]
    overlap_m = sim.rad[i] + sim.rad[j] - np.linalg.norm(sim.pos[i] - sim.pos[j], axis=1)
    touching = overlap_m > 0
    e = springs(sim.law, overlap_m[touching], sim.hist[:m][touching])
    for w, (axis, pos, sign) in enumerate(zip(sim.w_axis, sim.w_pos, sim.w_sign)):
        overlap_m = sim.rad - sign * (sim.pos[:, axis] - pos)  # a particle's penetration of wall w
        touching = overlap_m > 0
        e += springs(sim.wall_law or sim.law, overlap_m[touching], sim.whist[touching, w])
    return e


@pytest.mark.parametrize("wall_law", [None, ContactLaw(4e4, 0.2, FrictionSpring(1e3, 0.05, 0.3))])
def test_compiled_sum_matches_the_formula_through_a_collapse(wall_law):
    channel = Channel(length_m=0.4, width_m=0.06, height_m=0.2, reservoir_length_m=0.06)
    rng = np.random.default_rng(3)
    radii = rng.uniform(0.004, 0.006, 120)
    scene = ColumnScene(channel, radii, 2000.0, seed_table1_law(), 2e-5, wall_law=wall_law)
    column = prepare_column(scene, 3, SettlingCriterion(min_time_s=0.05, max_time_s=0.15))
    sim = column.sim
    values = []

    def compare(snapshot):
        values.append((recoverable_elastic_energy_j(sim), reference(sim)))
        stored.append((elastic_energies_j(sim)[0], sim.elastic_energy_j()))

    stored = []
    from engine.column import Trigger

    run_collapse(column, channel, 0.1, [Trigger(0.01, compare)])
    got, want = np.array(values).T
    assert len(values) > 5 and want.max() > 0.0
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15 * want.max())
    got, want = np.array(stored).T
    assert np.all(want > np.array(values)[:, 1] * (1 - 1e-12))  # stored >= recoverable
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15 * want.max())


def test_capped_spring_counts_only_up_to_its_cap_and_empty_scene_is_zero():
    law = ContactLaw(2e4, 0.0, FrictionSpring(2e3, 0.0, 0.5))
    floor = [Wall("floor", 2, 0.0, +1.0)]
    sim = Simulation(np.array([[0.5, 0.5, 0.009]]), np.array([0.01]), 2000.0, law, floor, 1e-5)
    sim.whist[0, 0, :3] = [1.0, 0.0, 0.0]  # far beyond the cap
    delta = 0.001
    cap = (0.5 * 2e4 * delta) ** 2 / (2 * 2e3)
    assert recoverable_elastic_energy_j(sim) == pytest.approx(0.5 * 2e4 * delta**2 + cap, rel=1e-12)
    assert recoverable_elastic_energy_j(sim) == pytest.approx(reference(sim), rel=1e-12)
    empty = Simulation(np.zeros((0, 3)), np.zeros(0), 2000.0, law, floor, 1e-5)
    assert recoverable_elastic_energy_j(empty) == 0.0
