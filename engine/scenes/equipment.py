"""The designer's own equipment: named mesh walls, a fill, a release, and what a design
review measures (engine.observables.equipment).

Protocol: the grains are stacked loosely over the fill's footprint from its floor up
(engine.fill.fill_box), settle with every wall standing where it starts, and t = 0 is the
release: walls due at 0 are removed and every wall's motion is switched on (its start_s
and stop_s count from the release); a wall due later is removed at its time exactly (the
run steps up to it). A grain below the sink height has left (discharged: parked, and
counted through the planes it crossed on the way); a grain outside the domain escaped
through a gap (lost). The run ends when no grain is left in it, at rest, or at the end
time.

Observables: per measuring plane the net mass through it over time and its steady rate
(engine.observables.discharge.steady_mass_flow over 20-80% of the net mass); per wall
the mean force and torque the grains exert on it (the mesh loads' impulse over the run
after the release, divided by its time), and its peak force over the sample intervals;
per region the cell averages of solid fraction and velocity over its window; the
deposit's height over the grid at the end; the run-out along an axis (the mass quantile of
the grains' front surfaces, the seed's definition) at each sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fill import fill_box
from ..mesh import MeshWall, RigidMotion
from ..observables import discharge
from ..observables import equipment as obs
from ..observables.runout import mass_quantile
from ..simulation import Simulation
from .base import Grains, SceneKind


@dataclass(frozen=True)
class WallSpec:
    """One wall as placed before the release, its motion from the release, its removal time."""

    mesh: MeshWall
    motion: RigidMotion | None = None
    remove_at_s: float | None = None


@dataclass(frozen=True)
class Footprint:
    floor_m: float
    x_m: tuple[float, float]
    y_m: tuple[float, float]
    circle: tuple[float, float, float] | None = None  # centre x, centre y, radius


@dataclass(frozen=True)
class Pour:
    """Grains fed in through a horizontal inlet disc at a mass rate from the trigger on,
    moving down at speed_m_s, in batches a grain's diameter of fall apart."""

    centre_m: tuple[float, float, float]
    radius_m: float
    mass_rate_kg_s: float
    speed_m_s: float = 0.0


@dataclass(frozen=True)
class Plane:
    name: str
    point_m: tuple[float, float, float]
    normal: tuple[float, float, float]  # any length but zero
    radius_m: float | None = None

    @property
    def unit_normal(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=np.float64)
        return n / np.linalg.norm(n)


@dataclass(frozen=True)
class Region:
    name: str
    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]
    cells: tuple[int, int, int] = (1, 1, 1)
    window_s: tuple[float, float] | None = None


@dataclass(frozen=True)
class Spread:
    """The run-out along a horizontal axis (0: x, 1: y) from origin_m."""

    axis: int = 1
    origin_m: float = 0.0
    mass_fraction: float = 0.95


@dataclass(frozen=True)
class Grid:
    x_m: tuple[float, float]
    y_m: tuple[float, float]
    cells: tuple[int, int]


#: the default domain reaches this many largest grain diameters beyond the walls and the fill
DOMAIN_PAD_DIAMETERS = 10.0


class Equipment(SceneKind):
    name = "equipment"
    lost_means = ("the equipment's walls have a gap (grains left the domain), or grains leave an open exit (a chute's "
                  "end) beyond the default domain before they reach scene.sink_z_m: give scene.domain; or the time "
                  "step is too large for the impacts")

    def __init__(self, walls: list[WallSpec], fill: Footprint | None = None, *, pour: Pour | None = None, planes: list[Plane] = (), regions: list[Region] = (),
                 grid: Grid | None = None, spread: Spread | None = None, sink_z_m: float | None = None,
                 domain: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None):
        names = [w.mesh.name for w in walls]
        if len(set(names)) != len(names):
            raise ValueError(f"wall names must be unique: {names}")
        if (fill is None) == (pour is None):
            raise ValueError("give a fill or a pour, one of them")
        self.pour = pour
        self.needs_settling = pour is None
        self.queue: np.ndarray = np.zeros(0, dtype=np.int64)  # the grains still to pour, in order
        self.poured_kg = 0.0
        self.pour_times: list[float] = []  # when each batch went in
        self.deferred = 0  # grains a batch could not place (the inlet blocked)
        self.walls = list(walls)
        self.fill_region = fill
        self.planes = list(planes)
        self.regions = list(regions)
        self.grid = grid
        self.spread = spread
        self.sink_z_m = sink_z_m
        self.domain_given = domain
        self.moving_walls = any(w.motion is not None and w.motion.moves for w in walls)
        self.pending = sorted((w.remove_at_s, w.mesh.name) for w in walls if w.remove_at_s is not None)
        self.removed: dict[str, float] = {}
        self.banked: dict[str, np.ndarray] = {}  # each wall's impulse before the load arrays were last renewed
        self.last_total: dict[str, np.ndarray] = {}
        self.peak_force: dict[str, float] = {n: 0.0 for n in names}
        self.crossed = np.zeros((len(self.planes), 2))  # forward, back, kg
        self.side: np.ndarray | None = None  # (planes, N): signed distance at the last sample, NaN: not counted
        self.cells = [obs.CellAverages(r.low_m, r.high_m, r.cells) for r in self.regions]
        self.fill: dict = {}
        self.release_s: float | None = None
        self.last_sample_s: float | None = None
        self.load_times: list[float] = []  # the middle of each sample interval
        self.loads: dict[str, list[np.ndarray]] = {}  # each wall's mean force and torque over each interval
        self.deposit: np.ndarray | None = None

    # --- build and release ---------------------------------------------------------------

    def build(self, grains: Grains, rng: np.random.Generator) -> Simulation:
        self.rng = rng
        if self.pour is None:
            f = self.fill_region
            disc = None if f.circle is None else (1, f.circle[0], f.circle[1], f.circle[2])
            pos, rad = fill_box(grains.radius_m, f.x_m, f.y_m, rng, disc=disc, floor_m=f.floor_m)
        else:  # every grain waits in a store beside the equipment, parked, until it is poured
            rad = np.asarray(grains.radius_m, dtype=np.float64)
            pos = np.zeros((len(rad), 3))
        self.domain = self._domain(pos, rad)
        sim = Simulation(pos if self.pour is None else self._store(rad), rad, grains.density_kg_m3, grains.law, [],
                         grains.dt_s, wall_law=grains.wall_law, gravity_m_s2=grains.gravity_m_s2,
                         threads=grains.threads, threaded=grains.threaded, meshes=[w.mesh for w in self.walls])
        if self.pour is not None:
            sim.park(np.arange(sim.particle_count), sim.pos.copy())
            self.queue = np.arange(sim.particle_count)
        return sim

    def _store(self, rad: np.ndarray) -> np.ndarray:
        """Rest places for the grains to pour: a lattice beside the domain (beyond its high x)."""
        spacing = 2.2 * float(rad.max()) + 0.1 * float(rad.min())
        row = int(math.ceil(math.sqrt(len(rad))))
        k = np.arange(len(rad))
        layer, rest = np.divmod(k, row * row)
        iy, ix = np.divmod(rest, row)
        low, high = self.domain
        origin = np.array([high[0] + 10.0 * spacing, low[1], low[2]])
        return origin + np.column_stack([ix * spacing, iy * spacing, layer * spacing])

    def _domain(self, pos: np.ndarray, rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.domain_given is not None:
            return np.asarray(self.domain_given[0], float), np.asarray(self.domain_given[1], float)
        pad = DOMAIN_PAD_DIAMETERS * 2.0 * float(rad.max())
        if self.pour is None:
            points = [pos + rad[:, None], pos - rad[:, None]]
        else:
            c, r = np.asarray(self.pour.centre_m), self.pour.radius_m
            points = [np.array([c - [r, r, 0.0], c + [r, r, 2.0 * float(rad.max())]])]
        points += [np.asarray(w.mesh.vertices_m) for w in self.walls]
        low = np.min([p.min(axis=0) for p in points], axis=0) - pad
        high = np.max([p.max(axis=0) for p in points], axis=0) + pad
        if self.sink_z_m is not None:
            low[2] = min(low[2], self.sink_z_m - pad)
        return low, high

    def after_settling(self, sim: Simulation) -> dict:
        if self.pour is not None:
            self.fill = {"height_m": None, "top_m": None, "mass_kg": float(sim.mass.sum())}
            return self.fill
        top = float(np.max(sim.pos[:, 2] + sim.rad))
        bottom = float(np.min(sim.pos[:, 2] - sim.rad))  # the settled bed may lie below the fill's floor (a cone)
        self.fill = {"height_m": top - bottom, "top_m": top, "mass_kg": float(sim.mass.sum())}
        return self.fill

    def release(self, sim: Simulation) -> None:
        self.release_s = sim.time_s
        if self.pour is not None:
            self.interval_s = self._pour_interval_s(sim)
            self.next_pour_s = sim.time_s
        sim.mesh.reset_load()  # the loads count from the release: the settling's are not the run's
        for wall in self.walls:
            if wall.motion is not None and wall.motion.moves:
                sim.set_mesh_motion(wall.mesh.name, wall.motion)
        self._remove_due(sim)
        self.side = np.stack([obs.signed_distance_m(sim.pos, p.point_m, p.unit_normal) for p in self.planes]) \
            if self.planes else np.zeros((0, sim.particle_count))
        self.side[:, sim.parked] = np.nan  # a grain waiting to be poured is in no plane's count yet

    def next_event_s(self, time_s: float) -> float | None:
        times = [self.pending[0][0]] if self.pending else []
        if self.pour is not None and self.queue.size:
            times.append(self.next_pour_s)
        return min(times) if times else None

    def on_event(self, sim: Simulation) -> None:
        self._remove_due(sim)
        if self.pour is not None and self.queue.size and sim.time_s >= self.next_pour_s - 0.5 * sim.dt_s:
            self._pour(sim)

    # --- the pour ------------------------------------------------------------------------

    def _pour_interval_s(self, sim: Simulation) -> float:
        """A batch a diameter of fall apart: the time a grain leaving the inlet takes to fall
        one diameter (from speed_m_s under gravity), at least a step."""
        d = 2.0 * float(sim.rad.max())
        g = abs(sim.gravity_m_s2)
        v = self.pour.speed_m_s
        return max((math.sqrt(v * v + 2.0 * g * d) - v) / g, sim.dt_s)

    def _pour(self, sim: Simulation) -> None:
        """The grains due by the next batch (the rate times the time since the trigger, one
        interval ahead: the first batch goes in at the trigger), placed at random
        in the inlet's disc one layer deep, away from every grain already in the run; those
        with no room wait for the next batch."""
        due_kg = self.pour.mass_rate_kg_s * (sim.time_s - self.release_s + self.interval_s)  # to the next batch
        masses = sim.mass[self.queue]
        count = int(np.searchsorted(np.cumsum(masses), due_kg - self.poured_kg + 1e-12 * due_kg, side="right"))
        self.next_pour_s = sim.time_s + self.interval_s
        if count == 0:
            return
        batch = self.queue[:count]
        r_max = float(sim.rad[batch].max())
        pos, order = self._places(sim, batch, r_max)
        keep = np.flatnonzero(order >= 0)
        placed = batch[order[keep]]
        if placed.size:
            velocity = np.tile([0.0, 0.0, -self.pour.speed_m_s], (placed.size, 1))
            sim.unpark(placed, pos[keep], velocity)
            for k, plane in enumerate(self.planes):  # they appear where they are: no crossing
                self.side[k, placed] = obs.signed_distance_m(sim.pos[placed], plane.point_m, plane.unit_normal)
            self.poured_kg += float(sim.mass[placed].sum())
            self.pour_times.append(sim.time_s)
        self.deferred += count - placed.size
        self.queue = np.concatenate([np.setdiff1d(batch, placed, assume_unique=True), self.queue[count:]]) \
            if placed.size < count else self.queue[count:]

    def _places(self, sim: Simulation, batch: np.ndarray, r_max: float) -> tuple[np.ndarray, np.ndarray]:
        """Random sequential places for `batch` in the inlet's disc, centres one r_max below
        the inlet plane, clear of the grains in the run and of each other: (positions,
        index into batch of each placed grain, -1 for a place not found)."""
        cx, cy, cz = self.pour.centre_m
        room = max(self.pour.radius_m - r_max, 0.0)
        active = np.flatnonzero(~sim.parked)
        near = active[np.abs(sim.pos[active, 2] - (cz - r_max)) < 4.0 * r_max]
        others_p = np.concatenate([sim.pos[near], np.zeros((batch.size, 3))])  # then each grain placed
        others_r = np.concatenate([sim.rad[near], np.zeros(batch.size)])
        used = len(near)
        out = np.zeros((batch.size, 3))
        order = np.full(batch.size, -1)
        n = 0
        for i, k in enumerate(batch):
            r = sim.rad[k]
            for _ in range(30):
                rho = room * math.sqrt(self.rng.uniform())
                phi = self.rng.uniform(0.0, 2.0 * math.pi)
                p = np.array([cx + rho * math.cos(phi), cy + rho * math.sin(phi), cz - r_max])
                gap = np.sum((others_p[:used] - p) ** 2, axis=1) > (others_r[:used] + r) ** 2 * 1.0001
                if gap.all():
                    out[n], order[n] = p, i
                    others_p[used], others_r[used] = p, r
                    n += 1
                    used += 1
                    break
        return out, order

    def _remove_due(self, sim: Simulation) -> None:
        due = [name for at, name in self.pending if at <= sim.time_s + 0.5 * sim.dt_s]
        if not due:
            return
        self._bank(sim)
        for name in due:
            sim.remove_mesh(name)
            self.removed[name] = sim.time_s
        self.pending = [(at, name) for at, name in self.pending if name not in due]

    def _bank(self, sim: Simulation) -> None:
        """Keep each wall's impulse so far: renewing the mesh arrays (a removal, a motion)
        zeroes the load."""
        impulse = sim.mesh.impulse()
        for k, name in enumerate(sim.mesh.names):
            self.banked[name] = self.banked.get(name, np.zeros(6)) + impulse[k]
        sim.mesh.reset_load()

    def _impulse(self, sim: Simulation) -> dict[str, np.ndarray]:
        impulse = sim.mesh.impulse()
        now = {name: self.banked.get(name, np.zeros(6)).copy() for name in self.peak_force}
        for k, name in enumerate(sim.mesh.names):
            now[name] = now[name] + impulse[k]
        return now

    # --- where grains go -----------------------------------------------------------------

    def sink(self, sim: Simulation) -> np.ndarray:
        if self.sink_z_m is None:
            return np.zeros(sim.particle_count, dtype=bool)
        return sim.pos[:, 2] < self.sink_z_m

    def lost(self, sim: Simulation) -> np.ndarray:
        low, high = self.domain
        outside = np.any((sim.pos < low) | (sim.pos > high), axis=1)
        return outside & ~self.sink(sim)

    def parking_origin(self, sim: Simulation) -> np.ndarray:
        low, _ = self.domain
        gap = 2.0 * float(sim.rad.max()) + sim.skin_m
        return np.array([low[0], low[1], low[2] - 6.0 * gap])

    def before_parking(self, sim: Simulation, indices: np.ndarray, samples: dict) -> None:
        """The leaving grains cross the planes on their way (counted here, where they are),
        then no more."""
        if self.side is None or not len(self.planes):
            return
        mask = np.zeros(sim.particle_count, dtype=bool)
        mask[indices] = True
        self._count_crossings(sim, mask)
        self.side[:, indices] = np.nan
        samples["discharged_kg"] = samples.get("discharged_kg", 0.0) + float(sim.mass[indices].sum())

    def _count_crossings(self, sim: Simulation, mask: np.ndarray) -> None:
        for k, plane in enumerate(self.planes):
            now = np.full(sim.particle_count, np.nan)
            now[mask] = obs.signed_distance_m(sim.pos[mask], plane.point_m, plane.unit_normal)
            inside = obs.within_disc(sim.pos, plane.point_m, plane.unit_normal, plane.radius_m,
                                     np.nan_to_num(now))
            forward, back = obs.crossed_mass_kg(self.side[k], now, sim.mass, inside)
            self.crossed[k] += (forward, back)
            self.side[k, mask] = now[mask]

    # --- samples -------------------------------------------------------------------------

    def sample(self, sim: Simulation, samples: dict) -> None:
        active = ~sim.parked
        if self.side is not None and len(self.planes):
            self._count_crossings(sim, active)
        t = sim.time_s
        samples.setdefault("time_s", []).append(t)
        samples.setdefault("plane_net_kg", []).append((self.crossed[:, 0] - self.crossed[:, 1]).tolist())
        samples.setdefault("in_equipment_kg", []).append(float(sim.mass[active].sum()))
        impulse = self._impulse(sim)
        last_t = self.last_sample_s
        if last_t is not None and t > last_t:
            self.load_times.append(0.5 * (t + last_t))
            for name, total in impulse.items():
                load = (total - self.last_total.get(name, np.zeros(6))) / (t - last_t)
                self.loads.setdefault(name, []).append(load)
                self.peak_force[name] = max(self.peak_force[name], float(np.linalg.norm(load[:3])))
        self.last_total = impulse
        self.last_sample_s = t
        if self.spread is not None:
            samples.setdefault("runout_m", []).append(self._runout(sim, active))
        for region, cells in zip(self.regions, self.cells):
            lo, hi = region.window_s if region.window_s is not None else (0.0, math.inf)
            if lo <= t <= hi:
                cells.add(sim.pos[active], sim.vel[active], sim.rad[active], sim.mass[active])

    def _runout(self, sim: Simulation, active: np.ndarray) -> float | None:
        if not active.any():
            return None
        a = self.spread.axis
        front = sim.pos[active, a] + sim.rad[active] - self.spread.origin_m
        return float(mass_quantile(front, sim.mass[active], self.spread.mass_fraction))

    def done(self, sim: Simulation, samples: dict) -> bool:
        return not self.busy(sim) and not bool((~sim.parked).any())

    def busy(self, sim: Simulation) -> bool:
        return self.pour is not None and self.queue.size > 0

    # --- the block -----------------------------------------------------------------------

    def observe(self, sim: Simulation, samples: dict, fill: dict) -> dict:
        t = np.asarray(samples["time_s"], dtype=np.float64)
        net = np.asarray(samples["plane_net_kg"], dtype=np.float64).reshape(len(t), len(self.planes))
        duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
        planes = []
        for k, plane in enumerate(self.planes):
            entry = {"name": plane.name, "net_mass_kg": float(net[-1, k]) if len(t) else 0.0,
                     "forward_mass_kg": float(self.crossed[k, 0]), "back_mass_kg": float(self.crossed[k, 1]),
                     "mean_mass_flow_kg_s": float(net[-1, k] / duration) if duration > 0.0 else None,
                     "net_mass_series_kg": net[:, k].tolist()}
            try:
                fit = discharge.steady_mass_flow(t, net[:, k])
                entry.update(mass_flow_kg_s=fit.mass_flow_kg_s, mass_flow_sigma_kg_s=fit.sigma_kg_s,
                             steady_window_s=list(fit.window_s), mass_flow_method=fit.method)
            except ValueError as exc:  # nothing crossed, or too few samples in the 20-80% window
                entry.update(mass_flow_kg_s=None, mass_flow_sigma_kg_s=None, steady_window_s=None,
                             mass_flow_method=f"not fitted: {exc}")
            planes.append(entry)
        impulse = self._impulse(sim)
        walls = []
        for wall in self.walls:
            name = wall.mesh.name
            end = self.removed.get(name, sim.time_s)
            span = end - (self.release_s if self.release_s is not None else 0.0)
            total = impulse[name]
            force = total[:3] / span if span > 0.0 else np.zeros(3)
            torque = total[3:] / span if span > 0.0 else np.zeros(3)
            walls.append({"name": name, "mean_force_n": float(np.linalg.norm(force)),
                          "mean_force_vector_n": force.tolist(), "mean_torque_n_m": torque.tolist(),
                          "torque_about_m": list(wall.motion.centre_m) if wall.motion is not None else [0.0, 0.0, 0.0],
                          "peak_force_n": self.peak_force[name], "removed_at_s": self.removed.get(name),
                          "moves": wall.motion is not None and wall.motion.moves,
                          "own_law": wall.mesh.law is not None,
                          "triangles": int(len(wall.mesh.triangles))})
        regions = [{"name": r.name, "cells": list(r.cells), "window_s": list(r.window_s) if r.window_s else None,
                    **cells.summary()} for r, cells in zip(self.regions, self.cells)]
        active = ~sim.parked
        block = {"planes": planes, "walls": walls, "regions": regions,
                 "time_s": t.tolist(), "in_equipment_series_kg": samples["in_equipment_kg"],
                 "fill_height_m": fill.get("height_m"), "fill_mass_kg": fill.get("mass_kg"),
                 "discharged_mass_kg": samples.get("discharged_kg", 0.0),
                 "residual_mass_kg": float(sim.mass[active].sum()),
                 "domain_m": {"min": self.domain[0].tolist(), "max": self.domain[1].tolist()},
                 "sink_z_m": self.sink_z_m}
        if self.pour is not None:
            times = self.pour_times
            span = times[-1] - times[0] if len(times) > 1 else 0.0
            block["pour"] = {"mass_rate_kg_s": self.pour.mass_rate_kg_s, "poured_mass_kg": self.poured_kg,
                             "poured_count": int(sim.particle_count - self.queue.size),
                             "waiting_count": int(self.queue.size), "batches": len(times),
                             "started_s": times[0] if times else None, "ended_s": times[-1] if times else None,
                             "achieved_rate_kg_s": self.poured_kg / span if span > 0.0 else None,
                             "deferred_grains": self.deferred, "interval_s": self.interval_s}
        if self.spread is not None:
            block["runout"] = {"axis": "xy"[self.spread.axis], "origin_m": self.spread.origin_m,
                               "mass_fraction": self.spread.mass_fraction, "final_m": self._runout(sim, active),
                               "series_m": samples.get("runout_m", [])}
        if self.grid is not None:
            height = obs.deposit_height_m(sim.pos[active], sim.rad[active], self.grid.x_m, self.grid.y_m,
                                          self.grid.cells)
            self.deposit = height
            covered = np.isfinite(height)
            block["deposit"] = {"x_m": list(self.grid.x_m), "y_m": list(self.grid.y_m), "cells": list(self.grid.cells),
                                "max_height_m": float(np.nanmax(height)) if covered.any() else None,
                                "mean_height_m": float(np.nanmean(height)) if covered.any() else None,
                                "covered_fraction": float(covered.mean())}
        return block

    def arrays(self) -> dict:
        """What result.h5 keeps beside the block (after observe), by group: each region's cell
        averages, the deposit's height grid, each wall's mean force and torque over each
        sample interval (at the interval's middle; zero once it is removed)."""
        out = {f"fields/regions/{r.name}": {"solid_fraction": c.solid_fraction(), "velocity_m_s": c.velocity_m_s(),
                                            "low_m": np.asarray(r.low_m), "high_m": np.asarray(r.high_m)}
               for r, c in zip(self.regions, self.cells)}
        if self.deposit is not None:
            out["fields/deposit"] = {"height_m": self.deposit, "x_m": np.asarray(self.grid.x_m),
                                     "y_m": np.asarray(self.grid.y_m)}
        times = np.asarray(self.load_times)
        for name, loads in self.loads.items():
            series = np.asarray(loads).reshape(-1, 6)
            out[f"observables/wall_loads/{name}"] = {"time_s": times[:len(series)], "force_n": series[:, :3],
                                                     "torque_n_m": series[:, 3:]}
        return out
