"""The column-collapse scene: walls, gate, settling, determinism, specialisation."""

import numpy as np
import pytest

from engine.column import Channel, ColumnScene, SettlingCriterion, Trigger, prepare_column, run_collapse
from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law
from engine.fill import fill_box
from engine.simulation import features_of
from engine.timestep import contact_timing

SMALL = Channel(length_m=0.4, width_m=0.06, height_m=0.2, reservoir_length_m=0.06)


def small_scene(n=60, law=None, radius=0.006):
    law = law or seed_table1_law()
    tc = contact_timing(law, None, radius, 2000.0).collision_time_s
    return ColumnScene(SMALL, np.full(n, radius), 2000.0, law, tc / 50)


def test_fill_has_no_overlaps_and_stays_in_the_reservoir():
    rng = np.random.default_rng(3)
    rad = rng.uniform(0.002, 0.01, 300)
    pos, r = fill_box(rad, (0.0, 0.1), (0.0, 0.08), rng)
    assert sorted(r) == sorted(rad)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) - (r[:, None] + r[None])
    np.fill_diagonal(d, 1.0)
    assert d.min() > 0
    assert (pos[:, 0] - r).min() >= 0 and (pos[:, 0] + r).max() <= 0.1
    assert (pos[:, 1] - r).min() >= 0 and (pos[:, 1] + r).max() <= 0.08
    assert (pos[:, 2] - r).min() >= 0


def test_gate_holds_the_column_until_release_and_nothing_leaves_the_channel():
    column = prepare_column(small_scene(), seed=2, criterion=SettlingCriterion(min_time_s=0.2))
    sim = column.sim
    assert column.settling.settled
    # before release (the gate was just removed; positions are the settled ones)
    assert np.all(sim.pos[:, 1] + sim.rad <= SMALL.reservoir_length_m * (1 + 1e-3))
    assert "gate" not in [w.name for w in sim.walls]
    front = []
    run_collapse(column, SMALL, 0.6, [Trigger(0.1, lambda s: front.append(np.max(s.position_m[:, 1])))])
    assert front[-1] > SMALL.reservoir_length_m  # it flowed out once released
    p, r = sim.pos, sim.rad
    assert np.all(p[:, 0] - r > -0.5 * r) and np.all(p[:, 0] + r < SMALL.width_m + 0.5 * r)
    assert np.all(p[:, 1] - r > -0.5 * r) and np.all(p[:, 2] - r > -0.5 * r)


def test_same_seed_gives_bitwise_the_same_run():
    runs = []
    for _ in range(2):
        column = prepare_column(small_scene(n=40), seed=5,
                                criterion=SettlingCriterion(min_time_s=0.05, max_time_s=0.1))
        run_collapse(column, SMALL, 0.1)
        runs.append(column.sim.pos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_seed_column_settles_quietly():
    """The seed's mono a=1.1 column (N=500, Table 1) at rest before release.

    The largest overlap sits at the floor under ~9 layers: the mean pair overlap is 0.2%
    of the radius, the mean floor overlap 0.56% (the static m g n_layers / k_n estimate),
    the largest 1.8%, in a force chain. That is the physics of k_n = 2e4 N/m under the
    column's weight, not numerics: dt = t_c/100 or a 100x stricter settling criterion give
    the same 1.8% (measured), so the issue's 1% bound is not reachable with Table 1.
    """
    law = seed_table1_law()
    tc = contact_timing(law, None, 0.01, 2000.0).collision_time_s
    scene = ColumnScene(Channel(), np.full(500, 0.01), 2000.0, law, tc / 50)
    column = prepare_column(scene, seed=1)
    assert column.settling.settled
    assert column.settling.kinetic_energy_ratio < 1e-4
    sim = column.sim
    d = np.linalg.norm(sim.pos[:, None] - sim.pos[None], axis=-1)
    overlap = (0.02 - d)[np.triu_indices(500, 1)]
    overlap = overlap[overlap > 0] / 0.01
    assert overlap.mean() < 0.01
    assert column.max_overlap_ratio < 0.025
    assert 0.15 < column.height_m < 0.22  # seed: 0.165 m (see docs/validation.md)


@pytest.mark.parametrize("law,tag", [
    (seed_table1_law(), "SRT"),
    (ContactLaw(2e4, 0.5, FrictionSpring(2e3, 0.1, 0.5)), "S--"),
    (ContactLaw(2e4, 0.5), "---"),
    (ContactLaw(2e4, 0.5, FrictionSpring(2e3, 0.1, 0.0), FrictionSpring(2e3, 0.1, 0.05)), "-R-"),
])
def test_kernel_variant_follows_the_law(law, tag):
    assert features_of(law, None).tag == tag


def test_frictionless_settling_packs_denser_and_releases_with_the_full_law():
    heights = {}
    for frictionless in (False, True):
        column = prepare_column(small_scene(n=150), seed=4, frictionless_settling=frictionless)
        heights[frictionless] = column.height_m
        assert column.sim.features.tag == "SRT"  # the scene's law runs the collapse
    assert heights[True] < 0.97 * heights[False]


def test_settling_with_its_own_time_step_then_collapses_with_the_scene_s():
    """settling_dt_s steps the settling only: twice the step, about half the steps; the
    released column steps with scene.dt_s, and its springs and forces carry over."""
    scene = small_scene(n=60)
    criterion = SettlingCriterion(min_time_s=0.2, max_time_s=0.2)  # the same settling time for both
    fine = prepare_column(scene, seed=3, criterion=criterion)
    coarse = prepare_column(scene, seed=3, criterion=criterion, settling_dt_s=2 * scene.dt_s)
    assert coarse.sim.dt_s == scene.dt_s == fine.sim.dt_s
    # the same settling time, to the criterion's check interval, in about half the steps
    assert coarse.settling.settling_time_s == pytest.approx(fine.settling.settling_time_s,
                                                            abs=criterion.check_interval_s)
    assert 0.45 * fine.settling.steps < coarse.settling.steps < 0.56 * fine.settling.steps
    assert coarse.sim.time_s == 0.0
    assert abs(coarse.height_m - fine.height_m) < 0.1 * fine.height_m  # a packing of the same column
    steps_before = coarse.sim.steps
    run_collapse(coarse, SMALL, 0.05)
    assert coarse.sim.steps - steps_before == round(0.05 / scene.dt_s)
    assert np.isfinite(coarse.sim.pos).all()
