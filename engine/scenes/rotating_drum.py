"""The rotating drum: a horizontal drum (axis along y, end walls at y = 0 and y = depth) part
filled, settled at rest, then turned at a constant speed from t = 0 to the end time.

Walls, all triangle meshes turning together about the axis through (0, y, R): the shell (a
64-faced prism whose faces stand at R) and the two end discs. The steady state is the last
two thirds of the run: the free surface's angle is fitted at each sample there
(engine.observables.drum.free_surface_angle) and averaged with a block-averaged standard
error; the drive torque is the mean axial torque the grains exert on the walls over that
window, with its sign turned (what the motor supplies). The regime is read from the grains'
motion over that window (engine.observables.drum.regime_from_flow: quiet spells between
avalanches, a curved surface, grains in flight, a bed held at the shell, a shell sliding
under the bed), beside the
regimes Mellmann (2001) gives for the Froude number (engine.verification.correlations); the
flowing layer's thickness is its depth on the centre line, averaged over the window.
"""

from __future__ import annotations

import math

import numpy as np

from ..fill import fill_box
from ..mesh import MeshWall, RigidMotion, cylinder, disc
from ..observables import drum as drum_obs
from ..simulation import Simulation
from ..verification.correlations import mellmann_regime
from .base import Grains, SceneKind

SEGMENTS = 64
STEADY_FROM = 1.0 / 3.0  # of the run after the trigger: the spin-up is left out


def _horizontal(mesh: MeshWall, radius_m: float) -> MeshWall:
    """A mesh made about the vertical axis through the origin, laid along y through (0, y, R)."""
    v = mesh.vertices_m
    return MeshWall(mesh.name, np.column_stack([v[:, 0], v[:, 2], v[:, 1] + radius_m]), mesh.triangles)


class RotatingDrum(SceneKind):
    name = "rotating_drum"
    moving_walls = True

    def __init__(self, diameter_m: float, depth_m: float, angular_speed_rad_s: float, gravity_m_s2: float,
                 end_time_s: float):
        self.radius_m = 0.5 * diameter_m
        self.depth_m = depth_m
        self.omega = angular_speed_rad_s
        self.froude = angular_speed_rad_s**2 * self.radius_m / gravity_m_s2
        self.gravity_m_s2 = gravity_m_s2
        self.centre_xz = (0.0, self.radius_m)
        self.torque_from: float | None = None
        self.steady_from_s = STEADY_FROM * end_time_s

    def build(self, grains: Grains, rng: np.random.Generator) -> Simulation:
        r = self.radius_m
        vertex_r = r / math.cos(math.pi / SEGMENTS)
        pos, rad = fill_box(grains.radius_m, (-r, r), (0.0, self.depth_m), rng, disc=(2, 0.0, r, r))
        walls = [_horizontal(cylinder("shell", vertex_r, 0.0, self.depth_m, segments=SEGMENTS), r),
                 _horizontal(disc("front", vertex_r, 0.0, segments=SEGMENTS), r),
                 _horizontal(disc("back", vertex_r, self.depth_m, segments=SEGMENTS), r)]
        return Simulation(pos, rad, grains.density_kg_m3, grains.law, [], grains.dt_s, wall_law=grains.wall_law,
                          gravity_m_s2=grains.gravity_m_s2, threads=grains.threads, threaded=grains.threaded,
                          meshes=walls)

    def after_settling(self, sim: Simulation) -> dict:
        volume = math.pi * self.radius_m**2 * self.depth_m
        solid = float(np.sum(4.0 / 3.0 * math.pi * sim.rad**3))
        return {"height_m": float(np.max(sim.pos[:, 2] + sim.rad)), "bulk_density_kg_m3": None,
                "solid_fraction_of_drum": solid / volume}

    def release(self, sim: Simulation) -> None:
        turning = RigidMotion(angular_velocity_rad_s=(0.0, self.omega, 0.0), centre_m=(0.0, 0.0, self.radius_m),
                              start_s=0.0)
        sim.set_meshes([m.with_motion(turning) for m in sim.mesh.meshes])

    def lost(self, sim: Simulation) -> np.ndarray:
        r = np.hypot(sim.pos[:, 0], sim.pos[:, 2] - self.radius_m)
        return (r > self.radius_m) | (sim.pos[:, 1] < 0.0) | (sim.pos[:, 1] > self.depth_m)

    def parking_origin(self, sim: Simulation) -> np.ndarray:
        gap = 2.0 * float(sim.rad.max()) + sim.skin_m
        return np.array([-self.radius_m, -self.depth_m - 4.0 * gap, -4.0 * gap])

    def sample(self, sim: Simulation, samples: dict) -> None:
        samples.setdefault("time_s", []).append(sim.time_s)
        active = ~sim.parked
        pos, rad, vel = sim.pos[active], sim.rad[active], sim.vel[active]
        try:
            surface = drum_obs.free_surface_angle(pos, rad, self.centre_xz, self.radius_m)
            angle = surface.angle_deg
        except ValueError:  # too few surface points
            surface, angle = None, math.nan
        samples.setdefault("angle_deg", []).append(angle)
        if sim.time_s >= self.steady_from_s:
            if self.torque_from is None:
                sim.mesh.reset_load()
                self.torque_from = sim.time_s
            self._sample_flow(pos, rad, vel, surface, samples)

    def _sample_flow(self, pos, rad, vel, surface, samples: dict) -> None:
        """The steady window's kinematics for the regime and the flowing layer (only there:
        the spin-up needs none of it)."""
        # off the solid-body rotation faster than a fifth of sqrt(g d): an avalanche's grains,
        # not a lifted bed's creep
        threshold = 0.2 * math.sqrt(self.gravity_m_s2 * 2.0 * float(rad.mean()))
        flow = samples.get("flow")
        if flow is None:  # the window's first sample
            flow = samples["flow"] = {"flowing": [], "airborne": [], "near_wall": [], "shell_speed": [],
                                      "layer_m": [], "profile": drum_obs.MeanSurfaceProfile()}
        flow["flowing"].append(drum_obs.flowing_fraction(pos, vel, self.centre_xz, self.omega, threshold))
        flow["airborne"].append(drum_obs.airborne_fraction(pos, rad) if rad.size >= 2 else math.nan)
        flow["near_wall"].append(drum_obs.near_wall_fraction(pos, rad, self.centre_xz, self.radius_m))
        flow["shell_speed"].append(drum_obs.shell_speed_ratio(pos, rad, vel, self.centre_xz, self.radius_m, self.omega))
        layer = math.nan
        if surface is not None:
            flow["profile"].add(surface)
            if surface.signed_angle_deg != 0.0:
                try:
                    layer = drum_obs.flowing_layer_thickness_m(pos, rad, vel, self.centre_xz, surface).thickness_m
                except ValueError:  # no grain on the centre line
                    pass
        flow["layer_m"].append(layer)

    def observe(self, sim: Simulation, samples: dict, fill: dict) -> dict:
        t = np.asarray(samples["time_s"])
        angles = np.asarray(samples["angle_deg"])
        steady = (t >= self.steady_from_s) & np.isfinite(angles)
        block: dict = {"froude_number": self.froude, "speed_rpm": self.omega * 60.0 / (2.0 * math.pi),
                       "diameter_m": 2.0 * self.radius_m, "depth_m": self.depth_m,
                       "fill_fraction": fill.get("solid_fraction_of_drum"),
                       "time_s": t.tolist(), "angle_series_deg": [a if math.isfinite(a) else None for a in angles],
                       "steady_window_s": [float(t[steady][0]), float(t[-1])] if steady.any() else None,
                       "mellmann_regimes": list(mellmann_regime(self.froude))}
        flow = samples.get("flow")
        if steady.sum() >= 4 and flow is not None and len(flow["flowing"]) >= 3:
            avg = drum_obs.time_average(angles[steady])
            guess = drum_obs.regime_from_flow(flow["flowing"], curvature=flow["profile"].curvature_ratio(),
                                              airborne=flow["airborne"], near_wall=flow["near_wall"],
                                              shell_speed=flow["shell_speed"])
            layers = np.asarray(flow["layer_m"], dtype=np.float64)
            layer = drum_obs.time_average(layers[np.isfinite(layers)]) if np.isfinite(layers).sum() >= 2 else None
            block.update(dynamic_angle_deg=avg.mean, dynamic_angle_sigma_deg=avg.sigma, regime=guess.regime,
                         angle_method=f"free surface over the middle half of its chord at each sample of the steady "
                                      f"window; {avg.method}", regime_method=guess.method,
                         regime_evidence={"quiet_fraction": guess.quiet_fraction, "avalanches": guess.avalanches,
                                          "flowing_fraction_median": guess.flowing_fraction_median,
                                          "curvature_ratio": guess.curvature_ratio,
                                          "airborne_fraction_median": guess.airborne_fraction_median,
                                          "near_wall_fraction_median": guess.near_wall_fraction_median,
                                          "shell_speed_ratio_median": guess.shell_speed_ratio_median,
                                          "samples": len(flow["flowing"])},
                         flowing_layer_thickness_m=None if layer is None else layer.mean,
                         flowing_layer_thickness_sigma_m=None if layer is None else layer.sigma)
        else:
            block.update(dynamic_angle_deg=None, dynamic_angle_sigma_deg=None, regime=None,
                         angle_method="too few samples in the steady window", regime_method=None)
        if self.torque_from is not None and sim.time_s > self.torque_from:
            impulse = sim.mesh.impulse()  # the grains' on the walls, about a point of the axis
            grains_on_walls = impulse[:, 4].sum() / (sim.time_s - self.torque_from)
            block["torque_n_m"] = float(-grains_on_walls * math.copysign(1.0, self.omega))  # the motor's
        else:
            block["torque_n_m"] = None
        return block
