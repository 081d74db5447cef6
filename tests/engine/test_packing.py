"""Sequential deposition (engine.packing) and the column it settles to (issue 29 section 4)."""

import hashlib
import math

import numpy as np
import pytest
from scipy.optimize import nnls

from engine.column import Channel, ColumnScene, SettlingCriterion, build_column, prepare_column
from engine.contact_law import seed_table1_law
from engine.fill import fill_box
from engine.observables.packing import packing_statistics
from engine.packing import ACTIVE, deposit_box, deposit_onto
from engine.timestep import contact_timing

BOX = ((0.0, 0.1), (0.0, 0.08))


def polydisperse(seed=3, n=400):
    rng = np.random.default_rng(seed)
    return rng, rng.uniform(0.004, 0.01, n)


def test_deposited_spheres_do_not_overlap_and_stay_in_the_box():
    rng, rad = polydisperse()
    pos, r = deposit_box(rad, *BOX, rng, floor_m=0.02)
    assert sorted(r) == sorted(rad)
    gap = np.linalg.norm(pos[:, None] - pos[None], axis=-1) - (r[:, None] + r[None])
    np.fill_diagonal(gap, 1.0)
    assert gap.min() >= 1e-3 * rad.min() * (1 - 1e-9)  # the default gap, brute force over all pairs
    eps = 1e-12  # (hi - r) + r rounds: a sphere against a wall touches it, to the last bit
    assert (pos[:, 0] - r).min() >= -eps and (pos[:, 0] + r).max() <= 0.1 + eps
    assert (pos[:, 1] - r).min() >= -eps and (pos[:, 1] + r).max() <= 0.08 + eps
    assert (pos[:, 2] - r).min() >= 0.02 - eps


def test_the_same_seed_deposits_the_same_packing():
    runs = [deposit_box(rad, *BOX, rng) for rng, rad in (polydisperse(5), polydisperse(5))]
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    rng, rad = polydisperse(6)
    assert not np.array_equal(deposit_box(rad, *BOX, rng)[0], runs[0][0])


def unheld(pos, r, of=None):
    """How many spheres (of the indices `of`; all by default) are not held in BOX: the upward
    vertical not a non-negative sum of the normals of their contacts (spheres within the
    kernel's reach of ACTIVE gaps, walls, floor), the condition the roll stops on."""
    gap = 1e-3 * r.min()
    reach = (ACTIVE + 0.5) * gap
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) - (r[:, None] + r[None])
    np.fill_diagonal(d, 1.0)
    count = 0
    for i in range(len(r)) if of is None else of:
        normals = [(pos[i] - pos[j]) / np.linalg.norm(pos[i] - pos[j]) for j in np.nonzero(d[i] < reach)[0]]
        x, y, z = pos[i]
        walls = ((x - r[i], (1, 0, 0)), (0.1 - x - r[i], (-1, 0, 0)), (y - r[i], (0, 1, 0)),
                 (0.08 - y - r[i], (0, -1, 0)), (z - r[i], (0, 0, 1)))
        normals += [np.array(n, float) for side, n in walls if side < reach]
        residual = nnls(np.array(normals).T, np.array([0.0, 0.0, 1.0]))[1] if normals else 1.0
        count += residual > 1e-6
    return count


def test_every_deposited_sphere_is_held_by_its_contacts():
    """Stable under gravity without friction (unheld). A loose fill (engine.fill) fails it for
    most spheres."""
    rng, rad = polydisperse(n=800)
    assert unheld(*deposit_box(rad, *BOX, rng)) <= 2  # 0 here; 0-3 of 800 over seeds 3-5 (a roll out of steps)
    rng, rad = polydisperse(n=800)
    assert unheld(*fill_box(rad, *BOX, rng)) > 400


def test_spheres_deposited_onto_a_fixed_bed_rest_on_it_clear_of_everything():
    """deposit_onto: the bed stays where it is; every new sphere lies in the box, a gap clear of
    the bed and of the other new ones (brute force over all pairs), held, on top of the bed."""
    rng, rad = polydisperse(n=500)
    bed, bed_r = deposit_box(rad[:400], *BOX, rng)
    new = deposit_onto(bed, bed_r, rad[400:], *BOX, rng)
    assert new.shape == (100, 3)
    pos, r = np.vstack([bed, new]), np.concatenate([bed_r, rad[400:]])
    gap = np.linalg.norm(new[:, None] - pos[None], axis=-1) - (rad[400:, None] + r[None])
    gap[np.arange(100), 400 + np.arange(100)] = 1.0
    assert gap.min() >= 1e-3 * rad[400:].min() * (1 - 1e-9)
    eps = 1e-12
    assert (new[:, 0] - rad[400:]).min() >= -eps and (new[:, 0] + rad[400:]).max() <= 0.1 + eps
    assert (new[:, 1] - rad[400:]).min() >= -eps and (new[:, 1] + rad[400:]).max() <= 0.08 + eps
    assert unheld(pos, r, of=range(400, 500)) <= 1
    assert np.median(new[:, 2]) > np.median(bed[:, 2])  # they landed on the bed, not in it
    rng2, _ = polydisperse(n=500)
    deposit_box(rad[:400], *BOX, rng2)
    np.testing.assert_array_equal(deposit_onto(bed, bed_r, rad[400:], *BOX, rng2), new)  # seeded


def test_a_deposited_monodisperse_box_has_the_random_deposition_solid_fraction():
    """Visscher and Bolsterli's 0.582 (Jullien and Meakin's 0.5815) for an unbounded bed. The
    core here (4000 spheres in a box 15 diameters wide, ~800 spheres in the core) measured
    0.586 (seed 1); the band allows the sampling spread of ~0.01 of so few spheres and stays
    below a poured column's 0.60 and random close packing's 0.64."""
    rng = np.random.default_rng(1)
    pos, r = deposit_box(np.full(4000, 0.01), (0.0, 0.3), (0.0, 0.3), rng)
    stats = packing_statistics(pos, r, (0.0, 0.3), (0.0, 0.3))
    assert 0.565 < stats.core_solid_fraction < 0.60


def test_the_poured_default_fills_as_before():
    """packing "poured" is the default and engine.fill's RSA unchanged (the digest is of this
    fill on the commit before issue 29), so a request of before settles to the same bits."""
    law = seed_table1_law()
    scene = ColumnScene(Channel(length_m=0.4, width_m=0.06, height_m=0.2, reservoir_length_m=0.06),
                        np.full(60, 0.006), 2000.0, law, 1e-4)
    sims = [build_column(scene, np.random.default_rng(2)), build_column(scene, np.random.default_rng(2), "poured")]
    np.testing.assert_array_equal(sims[0].pos, sims[1].pos)
    pos, _ = fill_box(scene.radius_m, (0.0, 0.06), (0.0, 0.06), np.random.default_rng(2))  # build_column's call
    assert hashlib.sha256(pos.tobytes()).hexdigest()[:16] == POURED_DIGEST


POURED_DIGEST = "a462f7e35a91db48"  # engine.fill.fill_box at d656a2f (before issue 29), seed 2


def column_statistics(packing: str, seed: int):
    law = seed_table1_law()
    tc = contact_timing(law, None, 0.01, 2000.0).collision_time_s
    channel = Channel(length_m=1.5, width_m=0.25, height_m=0.9, reservoir_length_m=0.3)
    scene = ColumnScene(channel, np.full(2000, 0.01), 2000.0, law, tc / 50)
    column = prepare_column(scene, seed, SettlingCriterion(), settling_dt_s=tc / 25, packing=packing)
    assert column.settling.settled
    sim = column.sim
    return column.settling, packing_statistics(sim.pos, sim.rad, (0.0, channel.width_m),
                                               (0.0, channel.reservoir_length_m),
                                               normal_stiffness_n_m=law.normal_stiffness_n_m)


@pytest.fixture(scope="module")
def settled_pair():
    seeds = (1, 2, 3)
    return {p: [column_statistics(p, s) for s in seeds] for p in ("poured", "deposited")}


def test_a_deposited_column_settles_to_the_poured_ones_statistics(settled_pair):
    """2000 spheres (Table 1) in a 0.25 m x 0.3 m reservoir, H ~ 0.22 m; seeds 1-3, means.

    Tolerances (docs/accuracy.md, "A deposited packing"): H within 2% (the seeds' spread of
    the poured H is 1%); core solid fraction within 0.015 (its seed spread 0.007); mean
    coordination within 0.3 contacts (spread 0.03; a geometric packing starts with every
    sphere on three supports, the relaxation opens some); mean normal force within 15% and the
    fraction of contacts above twice the mean within 0.02 (the weight fixes the mean to within
    what the walls carry, which differs by history). Measured: H +1.2%, core solid fraction
    +0.003, coordination +0.03, mean force -5%, strong fraction +0.001. A column settled as
    deposited (stretch 1, no fall) misses H by +6% and the mean force by -25%: the test can
    fail.
    """
    def mean(packing, name):
        return float(np.mean([getattr(stats, name) for _, stats in settled_pair[packing]]))

    poured, deposited = ({k: mean(p, k) for k in ("height_m", "core_solid_fraction", "coordination_number",
                                                  "mean_normal_force_n", "strong_force_fraction")}
                         for p in ("poured", "deposited"))
    assert abs(deposited["height_m"] / poured["height_m"] - 1) < 0.02
    assert abs(deposited["core_solid_fraction"] - poured["core_solid_fraction"]) < 0.015
    assert abs(deposited["coordination_number"] - poured["coordination_number"]) < 0.3
    assert abs(deposited["mean_normal_force_n"] / poured["mean_normal_force_n"] - 1) < 0.15
    assert abs(deposited["strong_force_fraction"] - poured["strong_force_fraction"]) < 0.02


def test_a_deposited_column_comes_to_rest_sooner(settled_pair):
    poured = np.mean([report.settling_time_s for report, _ in settled_pair["poured"]])
    deposited = np.mean([report.settling_time_s for report, _ in settled_pair["deposited"]])
    assert deposited < 0.8 * poured
    assert math.isfinite(deposited)


def test_a_tube_holds_every_deposited_sphere():
    """disc (1, x, y, R), as engine.fill.fill_box takes it: every sphere inside the circle too."""
    rng, rad = polydisperse(7, 300)
    pos, r = deposit_box(rad, (0.0, 0.1), (0.0, 0.1), rng, disc=(1, 0.05, 0.05, 0.05))
    rho = np.hypot(pos[:, 0] - 0.05, pos[:, 1] - 0.05)
    assert (rho + r).max() <= 0.05 + 1e-12 and (pos[:, 2] - r).min() >= -1e-12
    with pytest.raises(ValueError, match="vertical tube"):
        deposit_box(rad, (0.0, 0.1), (0.0, 0.1), rng, disc=(2, 0.05, 0.05, 0.05))
