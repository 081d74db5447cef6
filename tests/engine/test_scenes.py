"""The bench-test scene kinds in the engine (issue 27): a silo discharges what it holds and
no more, a leaking one fails loudly, the lifted tube leaves a heap lower and wider than the
column, a parked grain is out of the run."""

import numpy as np
import pytest

from engine.column import SettlingCriterion
from engine.contact_law import ContactLaw, FrictionSpring, collision_time_s
from engine.errors import SimulationFailed
from engine.mesh import MeshWall
from engine.scenes.base import Grains, Protocol, RestRule, run_scene
from engine.scenes.cylinder_lift import CylinderLift
from engine.scenes.hopper_discharge import SINK_DIAMETERS, HopperDischarge
from engine.scenes.rotating_drum import RotatingDrum

R = 0.003
RHO = 2000.0
LAW = ContactLaw(2e3, 0.2, FrictionSpring(2e2, 0.02, 0.5), FrictionSpring(2e2, 0.02, 0.1))
M = 4 / 3 * np.pi * R**3 * RHO
DT = collision_time_s(2e3, 0.2, M / 2) / 50
PROTOCOL = Protocol(SettlingCriterion(1e-3, 0.05, 0.3), 1.5, 0.01, rest=RestRule(1e-4, 0.1, 0.2))


def grains(n: int = 200) -> Grains:
    return Grains(np.full(n, R), RHO, LAW, None, DT)


def test_a_silo_discharges_what_it_holds_through_its_outlet():
    out = run_scene(HopperDischarge(0.06, 0.15, 0.03), grains(), PROTOCOL, 1)
    sim, block = out.sim, out.block
    assert out.particles_lost == 0 and out.stop_reason in ("at_rest", "done")
    total = float(sim.mass.sum())
    # every grain is discharged or left above the outlet
    assert block["discharged_kg"][-1] + block["residual_mass_kg"] == pytest.approx(total, rel=1e-12)
    assert np.all(np.diff(block["discharged_kg"]) >= 0.0)
    assert block["mass_flow_kg_s"] > 0.0 and 0.0 < block["mass_flow_sigma_kg_s"] < block["mass_flow_kg_s"]
    t0, t1 = block["steady_window_s"]
    assert 0.0 <= t0 < t1 <= sim.time_s
    # the discharged grains were taken out of the run below the outlet, at rest
    parked = sim.parked
    assert out.particles_sunk == parked.sum() > 0
    assert np.all(sim.pos[parked, 2] < -SINK_DIAMETERS * 0.03) and not sim.vel[parked].any()
    # a flat bottom keeps a residual heap beside the outlet
    assert block["residual_mass_kg"] > 0.0 and block["shape"] == "flat"
    assert out.walls == ["silo", "bottom", "plug"] and "plug" not in sim.mesh.names


class LeakySilo(HopperDischarge):
    """A silo with holes: `part` ("silo" or "bottom") without its triangles in the sector
    0-45 degrees (a slot in the wall, a gap in the floor)."""

    def __init__(self, part, *args):
        super().__init__(*args)
        self.part = part

    def build(self, grains, rng):
        sim = super().build(grains, rng)
        meshes = sim.mesh.meshes
        k = [m.name for m in meshes].index(self.part)
        mesh = meshes[k]
        centroid = mesh.vertices_m[mesh.triangles].mean(axis=1)
        angle = np.mod(np.arctan2(centroid[:, 1], centroid[:, 0]), 2 * np.pi)
        meshes[k] = MeshWall(self.part, mesh.vertices_m, mesh.triangles[angle > np.pi / 4])
        sim.set_meshes(meshes)
        return sim


@pytest.mark.parametrize("part", ["bottom", "silo"])
def test_a_silo_with_a_gap_fails_loudly(part):
    with pytest.raises(SimulationFailed) as failed:
        run_scene(LeakySilo(part, 0.06, 0.15, 0.03), grains(400), PROTOCOL, 1)
    assert failed.value.quantity == "particles_lost"
    assert "gap" in str(failed.value)


@pytest.mark.parametrize("speed", [None, 0.5])
def test_the_lifted_tube_leaves_a_heap_lower_and_wider_than_the_column(speed):
    kind = CylinderLift(0.03, speed, 0.3)
    out = run_scene(kind, grains(500), PROTOCOL, 1)  # a about 1.6: a heap some grains high
    heap = out.block
    assert heap["final_height_m"] < heap["initial_height_m"]
    assert heap["runout_radius_m"] > 0.9 * 0.03
    # the deposit's edge: beyond the tube and the 95 % radius, within the furthest grain's reach
    reach = float(np.max(np.hypot(out.sim.pos[:, 0], out.sim.pos[:, 1]) + out.sim.rad))
    assert heap["runout_radius_m"] - float(out.sim.rad.max()) <= heap["edge_radius_m"] <= reach
    assert heap["edge_radius_m"] > 0.03
    assert heap["lube_2004"]["measured_edge_ratio"] == pytest.approx((heap["edge_radius_m"] - 0.03) / 0.03)
    assert 0.0 < heap["angle_of_repose_deg"] < 45.0 and heap["angle_of_repose_sigma_deg"] > 0.0
    assert "tube" not in out.sim.mesh.names  # removed at once, or once lifted clear
    assert out.energy_checked is (speed is None)  # a moving wall does work


def test_a_turning_drum_tilts_its_bed_and_takes_a_driving_torque():
    """20 rpm in an 8 cm drum (Fr = 0.018): the bed turns up to a steady angle, the walls are
    driven against the grains' weight (a positive mean torque), and nothing escapes."""
    omega = 20.0 * 2.0 * np.pi / 60.0
    kind = RotatingDrum(0.08, 0.03, omega, 9.81, end_time_s=1.0)
    out = run_scene(kind, grains(), Protocol(SettlingCriterion(1e-3, 0.05, 0.3), 1.0, 0.01), 1)
    drum = out.block
    assert out.particles_lost == 0 and out.stop_reason == "end_time" and not out.energy_checked
    assert drum["froude_number"] == pytest.approx(omega**2 * 0.04 / 9.81)
    assert 10.0 < drum["dynamic_angle_deg"] < 60.0 and drum["dynamic_angle_sigma_deg"] > 0.0
    assert drum["torque_n_m"] > 0.0
    # the bed's weight held off-centre: M g times a lever below the drum's radius
    weight = float(out.sim.mass.sum()) * 9.81
    assert drum["torque_n_m"] < weight * 0.04
    assert drum["regime"] in ("slumping", "rolling", "cascading", "cataracting")
    assert drum["regime_evidence"]["shell_speed_ratio_median"] > 0.5  # the shell carries its bed


def test_a_smooth_shell_slides_under_its_bed():
    """The same drum at 40 rpm (Fr = 0.07) with frictionless walls: the shell slides under a bed
    that stays at the bottom, nearly flat (Mellmann's slipping), where the rough shell above
    carries its bed."""
    omega = 40.0 * 2.0 * np.pi / 60.0
    kind = RotatingDrum(0.08, 0.03, omega, 9.81, end_time_s=1.0)
    smooth = Grains(np.full(200, R), RHO, LAW, LAW.frictionless(), DT)
    out = run_scene(kind, smooth, Protocol(SettlingCriterion(1e-3, 0.05, 0.3), 1.0, 0.01), 1)
    drum = out.block
    assert drum["regime"] == "slipping" and out.particles_lost == 0
    assert abs(drum["regime_evidence"]["shell_speed_ratio_median"]) < 0.1
    assert drum["dynamic_angle_deg"] < 10.0
