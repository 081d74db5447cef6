"""The lifting-cylinder heap: grains settle in a vertical tube of radius R0 on a floor, the
tube is lifted at a speed (or removed at once), the heap spreads and comes to rest.

Walls: the floor z = 0 (a plane) and the tube (a 64-faced prism of triangles, its faces at
R0). A lifted tube is removed once its bottom clears the column's top by two diameters: from
then on it touches nothing and costs nothing. Grains beyond the floor's radius are lost.
Observables: the angle of repose of the flank (engine.observables.heap.angle_of_repose),
the run-out radius of 95% of the mass, the final height, the profile h(r), beside Lube et
al.'s (2004) axisymmetric laws at the column's aspect ratio a = H0 / R0.
"""

from __future__ import annotations

import math

import numpy as np

from ..fill import fill_box
from ..mesh import RigidMotion, cylinder
from ..observables import heap
from ..observables.discharge import CylinderRegion, bulk_density_kg_m3
from ..simulation import Simulation
from ..verification.correlations import lube_final_height_ratio, lube_runout_ratio
from ..walls import Wall
from .base import Grains, SceneKind

SEGMENTS = 64
CENTRE = (0.0, 0.0)
#: the gap, in largest diameters, that ends the deposit at its edge (the channel toe's: a gap of
#: a grain ends it; a heap's rim is a sparse single layer that closer contacts would cut short)
EDGE_GAP_DIAMETERS = 1.0


class CylinderLift(SceneKind):
    name = "cylinder_lift"
    lost_means = ("they rolled off the floor (scene.cylinder.floor_radius_m): a larger floor, or more rolling "
                  "resistance")

    def __init__(self, radius_m: float, lift_speed_m_s: float | None, floor_radius_m: float,
                 mass_fraction: float = 0.95):
        self.radius_m = radius_m
        self.lift_speed_m_s = lift_speed_m_s
        self.floor_radius_m = floor_radius_m
        self.mass_fraction = mass_fraction
        self.moving_walls = lift_speed_m_s is not None
        self.height_m = 0.0
        self.tube_on = True

    def build(self, grains: Grains, rng: np.random.Generator) -> Simulation:
        r0 = self.radius_m
        pos, rad = fill_box(grains.radius_m, (-r0, r0), (-r0, r0), rng, disc=(1, CENTRE[0], CENTRE[1], r0))
        top = float(np.max(pos[:, 2] + rad)) + 4.0 * float(rad.max())
        # vertices on the circumscribed circle: the faces stand at R0
        tube = cylinder("tube", r0 / math.cos(math.pi / SEGMENTS), 0.0, top, centre_xy=CENTRE, segments=SEGMENTS)
        return Simulation(pos, rad, grains.density_kg_m3, grains.law, [Wall("floor", 2, 0.0, +1.0)], grains.dt_s,
                          wall_law=grains.wall_law, gravity_m_s2=grains.gravity_m_s2, threads=grains.threads,
                          threaded=grains.threaded, meshes=[tube])

    def after_settling(self, sim: Simulation) -> dict:
        self.height_m = float(np.max(sim.pos[:, 2] + sim.rad))
        region = CylinderRegion(CENTRE, self.radius_m, 0.0, self.height_m)
        try:
            density = bulk_density_kg_m3(sim.pos, sim.rad, sim.mass, region, wall_margin_m=4.0 * float(sim.rad.max()))
        except ValueError:  # a column too small for the wall margins
            density = None
        return {"height_m": self.height_m, "aspect_ratio": self.height_m / self.radius_m,
                "bulk_density_kg_m3": density}

    def release(self, sim: Simulation) -> None:
        if self.lift_speed_m_s is None:
            sim.remove_mesh("tube")
            self.tube_on = False
        else:
            sim.set_mesh_motion("tube", RigidMotion(velocity_m_s=(0.0, 0.0, self.lift_speed_m_s), start_s=0.0))

    def lost(self, sim: Simulation) -> np.ndarray:
        return np.hypot(sim.pos[:, 0] - CENTRE[0], sim.pos[:, 1] - CENTRE[1]) > self.floor_radius_m

    def parking_origin(self, sim: Simulation) -> np.ndarray:
        gap = 2.0 * float(sim.rad.max()) + sim.skin_m
        return np.array([self.floor_radius_m + 4.0 * gap, 0.0, float(sim.rad.max()) + sim.skin_m])

    def clears(self, time_s: float, max_radius_m: float) -> bool:
        """Whether a lifted tube's bottom has cleared the column's top by two diameters at
        time_s (the sample at which it is removed; runout.engines.lammps schedules it so)."""
        return self.lift_speed_m_s is not None and \
            self.lift_speed_m_s * max(time_s, 0.0) > self.height_m + 4.0 * max_radius_m

    def sample(self, sim: Simulation, samples: dict) -> None:
        if self.tube_on and self.clears(sim.time_s, float(sim.rad.max())):
            sim.remove_mesh("tube")
            self.tube_on = False
        active = ~sim.parked
        samples.setdefault("time_s", []).append(sim.time_s)
        samples.setdefault("runout_radius_m", []).append(
            heap.runout_radius_m(sim.pos[active], sim.mass[active], CENTRE, self.mass_fraction))
        samples.setdefault("height_m", []).append(heap.final_height_m(sim.pos[active], sim.rad[active]))

    def observe(self, sim: Simulation, samples: dict, fill: dict) -> dict:
        active = ~sim.parked
        pos, rad, mass = sim.pos[active], sim.rad[active], sim.mass[active]
        r0, a = self.radius_m, fill["aspect_ratio"]
        runout = heap.runout_radius_m(pos, mass, CENTRE, self.mass_fraction)
        height = heap.final_height_m(pos, rad)
        d_max = 2.0 * float(sim.rad.max())
        r_centres, h = heap.axisymmetric_profile(pos, rad, CENTRE, d_max)
        keep = np.isfinite(h)
        edge = heap.edge_radius_m(pos, rad, CENTRE, EDGE_GAP_DIAMETERS * d_max)
        block = {
            "runout_radius_m": runout, "edge_radius_m": edge, "final_height_m": height, "aspect_ratio": a,
            "initial_height_m": fill["height_m"], "cylinder_radius_m": r0,
            "lift_speed_m_s": self.lift_speed_m_s, "mass_fraction": self.mass_fraction,
            "profile": {"r_m": r_centres[keep].tolist(), "h_m": h[keep].tolist(), "bin_width_m": d_max},
            "lube_2004": {"runout_ratio": float(lube_runout_ratio(a)), "final_height_ratio": float(lube_final_height_ratio(a)),
                          "measured_runout_ratio": (runout - r0) / r0, "measured_edge_ratio": (edge - r0) / r0,
                          "measured_final_height_ratio": height / r0,
                          "definition": "(R_inf - R0) / R0 and H_inf / R0 of Lube et al. 2004 (J. Fluid Mech. 508), "
                                        "engine.verification.correlations"},
            "time_s": samples.get("time_s", []), "runout_radius_series_m": samples.get("runout_radius_m", []),
            "height_series_m": samples.get("height_m", []),
        }
        # the flank above the first grain layer (a layer one grain thick spreads beyond the heap)
        fit = heap.angle_of_repose(pos, rad, CENTRE, height_m=height, base_m=d_max)
        fitted = math.isfinite(fit.angle_deg)  # NaN: fewer than two sectors had a flank to fit
        block.update(angle_of_repose_deg=fit.angle_deg if fitted else None,
                     angle_of_repose_sigma_deg=fit.sigma_deg if math.isfinite(fit.sigma_deg) else None,
                     angle_method=fit.method, angle_window_m=list(fit.window_m),
                     sector_angles_deg=[a if math.isfinite(a) else None for a in fit.sector_angles_deg])
        return block
