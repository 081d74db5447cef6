"""The designer's own equipment in the engine (issue 27, engine.scenes.equipment): the walls
carry the weight at rest, a plane counts exactly the mass that went through it, a wall goes
at its time, a moving wall pushes, a gap fails loudly; and the observables' pure parts
against brute force and closed forms."""

import math

import numpy as np
import pytest

from engine.column import SettlingCriterion
from engine.contact_law import ContactLaw, FrictionSpring, collision_time_s
from engine.errors import SimulationFailed
from engine.mesh import RigidMotion, box, cylinder, disc, rectangle
from engine.observables import equipment as obs
from engine.scenes.base import Grains, Protocol, RestRule, run_scene
from engine.scenes.equipment import Equipment, Footprint, Grid, Plane, Region, Spread, WallSpec

R = 0.003
RHO = 2000.0
LAW = ContactLaw(2e3, 0.2, FrictionSpring(2e2, 0.02, 0.5), FrictionSpring(2e2, 0.02, 0.1))
M = 4 / 3 * np.pi * R**3 * RHO
DT = collision_time_s(2e3, 0.2, M / 2) / 50
SETTLE = SettlingCriterion(1e-3, 0.05, 0.4)


def grains(n: int = 150) -> Grains:
    return Grains(np.full(n, R), RHO, LAW, None, DT)


def protocol(end_s: float, rest: bool = False) -> Protocol:
    return Protocol(SETTLE, end_s, 0.005, rest=RestRule(1e-4, 0.1, 0.2) if rest else None)


BIN = Footprint(0.0, (-0.03, 0.03), (-0.03, 0.03), (0.0, 0.0, 0.03))


def silo_walls(plug_at_s: float | None = None):
    r = 0.03 / math.cos(math.pi / 48)
    walls = [WallSpec(cylinder("bin", r, 0.0, 0.15)), WallSpec(disc("bottom", r, 0.0, hole_m=0.015))]
    if plug_at_s is not None:
        walls.append(WallSpec(disc("plug", 0.016, 0.0), remove_at_s=plug_at_s))
    return walls


def test_the_walls_of_a_bin_at_rest_carry_its_weight():
    walls = [WallSpec(box("bin", (-0.02, -0.02, 0.0), (0.02, 0.02, 0.2)))]
    fill = Footprint(0.0, (-0.02, 0.02), (-0.02, 0.02))
    out = run_scene(Equipment(walls, fill), grains(), protocol(0.15), 1)
    force = np.asarray(out.block["walls"][0]["mean_force_vector_n"])
    weight = float(out.sim.mass.sum()) * 9.81
    assert force[2] == pytest.approx(-weight, rel=0.02)  # the grains press the bin down with their weight
    assert abs(force[0]) < 0.02 * weight and abs(force[1]) < 0.02 * weight
    assert out.particles_lost == 0 and out.stop_reason == "end_time"
    # the load over time, interval by interval, averages to the mean
    loads = out.arrays["observables/wall_loads/bin"]
    dt = np.diff(out.block["time_s"])
    assert loads["force_n"].shape == (len(dt), 3)
    assert np.allclose((loads["force_n"] * dt[:, None]).sum(axis=0) / dt.sum(), force, rtol=1e-9, atol=1e-12)


def test_a_plane_counts_exactly_the_mass_that_went_through_it_and_the_plug_goes_at_its_time():
    planes = [Plane("outlet", (0.0, 0.0, -0.01), (0.0, 0.0, -2.0))]  # the normal need not be a unit
    kind = Equipment(silo_walls(plug_at_s=0.05), BIN, planes=planes, sink_z_m=-0.1)
    out = run_scene(kind, grains(), protocol(0.8), 1)
    sim, block = out.sim, out.block
    plane = block["planes"][0]
    # the net count telescopes: what is below the plane now (parked or not), as nothing was at the start
    below = float(sim.mass[sim.parked | (sim.pos[:, 2] < -0.01)].sum())
    assert plane["net_mass_kg"] == pytest.approx(below, rel=1e-12) and below > 0.0
    assert block["discharged_mass_kg"] == pytest.approx(float(sim.mass[sim.parked].sum()), rel=1e-12)
    assert out.particles_sunk == int(sim.parked.sum()) > 0
    plug = next(w for w in block["walls"] if w["name"] == "plug")
    assert plug["removed_at_s"] == pytest.approx(0.05, abs=DT)
    t = np.asarray(block["time_s"])
    series = np.asarray(plane["net_mass_series_kg"])
    assert not series[t < 0.05].any() and series[-1] == plane["net_mass_kg"]
    assert plane["mass_flow_kg_s"] > 0.0 and "plug" not in sim.mesh.names
    assert block["residual_mass_kg"] + block["discharged_mass_kg"] == pytest.approx(float(sim.mass.sum()))


def test_a_moving_plate_pushes_the_grains_ahead_of_it():
    floor = rectangle("floor", (-0.05, -0.05, 0.0), (0.1, 0.0, 0.0), (0.0, 0.3, 0.0))
    push = RigidMotion(velocity_m_s=(0.0, 0.1, 0.0), start_s=0.0, stop_s=0.5)
    plate = rectangle("plate", (-0.05, -0.031, 0.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.05))
    walls = [WallSpec(floor), WallSpec(plate, push),
             WallSpec(box("hold", (-0.02, -0.03, 0.0), (0.02, 0.02, 0.1)), remove_at_s=0.0)]
    fill = Footprint(0.0, (-0.02, 0.02), (-0.03, 0.02))
    kind = Equipment(walls, fill, spread=Spread(axis=1, origin_m=0.0))
    assert kind.moving_walls
    out = run_scene(kind, grains(100), protocol(0.6), 1)
    pushed = out.block["walls"][1]
    assert pushed["moves"] and pushed["mean_force_vector_n"][1] < 0.0  # the grains resist the push
    # every grain ends ahead of the plate, which stopped at y = -0.031 + 0.05
    assert np.all(out.sim.pos[:, 1] - out.sim.rad > -0.031 + 0.05 - 0.1 * R)
    assert out.block["runout"]["final_m"] > 0.02 and not out.energy_checked


def test_equipment_with_a_gap_fails_loudly():
    walls = silo_walls()[:1]  # the bin without its bottom
    with pytest.raises(SimulationFailed, match="escaped the equipment"):
        run_scene(Equipment(walls, BIN, domain=((-0.05, -0.05, -0.05), (0.05, 0.05, 0.3))), grains(), protocol(0.5), 1)


def test_region_cells_and_the_deposit_grid_are_filled():
    regions = [Region("bin", (-0.03, -0.03, 0.0), (0.03, 0.03, 0.06), (2, 2, 3))]
    kind = Equipment(silo_walls(plug_at_s=10.0), BIN, regions=regions, grid=Grid((-0.03, 0.03), (-0.03, 0.03), (3, 3)))
    out = run_scene(kind, grains(), protocol(0.05), 1)
    region = out.block["regions"][0]
    assert region["samples"] == len(out.block["time_s"]) and 0.2 < region["max_solid_fraction"] < 0.75
    assert out.arrays["fields/regions/bin"]["solid_fraction"].shape == (2, 2, 3)
    assert out.block["deposit"]["covered_fraction"] == 1.0
    assert out.block["deposit"]["max_height_m"] == pytest.approx(float(np.max(out.sim.pos[:, 2] + out.sim.rad)))


# --- the observables' pure parts ---------------------------------------------------------


def test_net_crossings_telescope_to_the_change_of_side():
    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(0.0, 0.3, (40, 25)), axis=0)  # 25 grains random-walking across s = 0
    mass = rng.uniform(1.0, 2.0, 25)
    net = sum(np.subtract(*obs.crossed_mass_kg(a, b, mass)) for a, b in zip(path[:-1], path[1:]))
    expected = float(mass[path[-1] >= 0.0].sum() - mass[path[0] >= 0.0].sum())
    assert net == pytest.approx(expected, rel=1e-12)


def test_the_deposit_height_is_the_highest_top_over_each_cell_as_brute_force_finds():
    rng = np.random.default_rng(4)
    pos = rng.uniform(0.0, 1.0, (300, 3))
    rad = rng.uniform(0.01, 0.02, 300)
    height = obs.deposit_height_m(pos, rad, (0.0, 1.0), (0.0, 1.0), (4, 5))
    for i in range(4):
        for j in range(5):
            over = (pos[:, 0] // 0.25 == i) & (pos[:, 1] // 0.2 == j)
            assert height[i, j] == pytest.approx(np.max(pos[over, 2] + rad[over]))


def test_cell_averages_of_a_cubic_lattice_give_its_solid_fraction_pi_over_six():
    a = 0.1
    grid = (np.arange(10) + 0.5) * a
    pos = np.array(np.meshgrid(grid, grid, grid, indexing="ij")).reshape(3, -1).T
    cells = obs.CellAverages((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2, 2, 2))
    vel = np.tile([1.0, 0.0, -2.0], (len(pos), 1))
    cells.add(pos, vel, np.full(len(pos), 0.5 * a), np.ones(len(pos)))
    assert np.allclose(cells.solid_fraction(), math.pi / 6.0)
    assert np.allclose(cells.velocity_m_s(), [1.0, 0.0, -2.0])


def test_a_pour_feeds_the_grains_at_its_rate_and_the_run_waits_for_it():
    from engine.scenes.equipment import Pour

    walls = [WallSpec(box("bin", (-0.025, -0.025, 0.0), (0.025, 0.025, 0.2)))]
    pour = Pour((0.0, 0.0, 0.15), 0.02, 0.05)
    kind = Equipment(walls, pour=pour, planes=[Plane("rim", (0.0, 0.0, 0.1), (0.0, 0.0, -1.0))])
    out = run_scene(kind, grains(), protocol(1.5, rest=True), 1)
    block, sim = out.block, out.sim
    fed = block["pour"]
    total = float(sim.mass.sum())
    assert fed["poured_count"] == sim.particle_count and fed["waiting_count"] == 0
    assert fed["poured_mass_kg"] == pytest.approx(total)
    # the rate asked, to a batch (the last batch's mass over the pour's span)
    assert fed["achieved_rate_kg_s"] == pytest.approx(0.05, rel=0.1)
    assert out.settling_steps == 0 and out.particles_lost == 0
    assert out.stop_reason == "at_rest" and sim.time_s > fed["ended_s"]  # not at rest while it pours
    # every grain came in above the rim and fell through it
    assert block["planes"][0]["net_mass_kg"] == pytest.approx(total, rel=1e-12)
    weight = np.asarray(block["walls"][0]["mean_force_vector_n"])
    assert weight[2] < 0.0 and not sim.parked.any()
