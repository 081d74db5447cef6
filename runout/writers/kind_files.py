"""The files of a bench-test scene's run: result.h5, plots, the ParaView files (with
"particles") and result.json (written last).

result.h5, after the H5MD conventions of runout.writers.h5md:
    /                        attrs: request, summary (JSON), description
    /h5md/...                creator, units (SI)
    /observables/<name>/{time, value}   the kind's series (run-out radius, height, discharged mass)
    /particles/all/{position, velocity}/{value (S, N, 3), time (S,), step (S,)}
                             S = 1 (the end) without "particles"; with it the frames (below),
                             the last the end; step counts steps from the start of the fill,
                             time seconds from the trigger; velocity's time and step are hard
                             links to position's
    /particles/all/angular_velocity/{value (S, N, 3), time, step}   with "particles"
    /particles/all/parked/{value (S, N) uint8, time, step}   1: taken out of the run
                             (discharged or lost) by then
    /particles/all/{radius, mass} (N,)
    /walls/<name>/{vertices (3T, 3), triangles (T, 3)}   the mesh walls standing at the end,
                             in metres (three corners a triangle, triangles indexing them)
    /walls/<name>/position/{value (F, 3T, 3), time (F,), step (F,)}   with "particles": the
                             wall's corners at each frame it stood in (a tube removed during the
                             run has fewer frames than the particles, and no `vertices`)
    /fields/regions/<name>/{solid_fraction (nx, ny, nz), velocity_m_s (nx, ny, nz, 3), low_m, high_m}
                             equipment: each region's cell averages over its window
    /fields/deposit/{height_m (nx, ny), x_m, y_m}   equipment: the deposit's height over the grid
    /observables/wall_loads/<name>/{time_s (S-1,), force_n (S-1, 3), torque_n_m (S-1, 3)}
                             equipment: each wall's mean load over each sample interval

Frames ("particles" in outputs): the state at t = 0 and then at the sample instant nearest
each multiple of run.trajectory_interval_s (default run.output_interval_s) after it, as the
column's trajectories, and the final state (where the run stopped: at rest, the silo empty,
or the end time). They are appended to the file-to-be result.h5 as they come
(runout.writers.h5frames.FrameStream): one frame in memory, whatever their number.

ParaView ("particles"): paraview/particles_NNNNNN.vtp (the grains: `id`, `radius`,
`velocity`, `angular_velocity`, `parked`), paraview/walls_NNNNNN.vtp (the mesh walls at the
same instant, a triangle a cell with its `wall` name and `wall_id`; empty once every mesh
wall is gone) and paraview/scene.pvd, which opens both as one time series of two blocks,
"particles" and "walls" (runout.writers.vtk's writers and encoding).

Plots (always): runout.writers.kind_plots.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_write, atomic_write_bytes, move_into_place
from .h5frames import FRAMES_FILE, FrameStream, _append, _extendable  # noqa: F401 (FRAMES_FILE re-exported)
from .h5md import _write_h5md_header, set_units
from .jsonable import dumps_json
from .result_json import write_result_json

RESULT_H5 = "result.h5"
RESULT_JSON = "result.json"
SERIES = {"runout_radius_series_m": ("runout_radius", "m"), "height_series_m": ("height", "m"),
          "discharged_kg": ("discharged_mass", "kg")}
PARAVIEW_INDEX = "scene.pvd"
WALLS_PATTERN = "walls_{index:06d}.vtp"


class KindFrames:
    """The frames of a kind's run with "particles", streamed into the file-to-be result.h5.

    Call it at every sample instant (run_scene's `on_sample`): it keeps the instants of its
    schedule, t = 0 and the sample nearest each multiple of `interval_s` (the samples are
    `sample_interval_s` apart), and copies the grains' state and the mesh walls' corners
    there; `finish(sim)` adds the final state when it is not the last frame already."""

    def __init__(self, path: str | Path, interval_s: float, sample_interval_s: float):
        self.stream = FrameStream(path)
        self.interval_s = float(interval_s)
        self.tolerance_s = 0.5 * float(sample_interval_s)
        self.due = 0  # the next multiple of interval_s to take
        self.last_step: int | None = None

    def __call__(self, sim) -> None:
        if self._reached(sim.time_s):
            self.append(sim)
            while self._reached(sim.time_s):  # the schedule's instants this sample stands for
                self.due += 1

    def _reached(self, time_s: float) -> bool:
        return time_s >= self.due * self.interval_s - self.tolerance_s

    def finish(self, sim) -> None:
        if self.last_step != sim.steps:
            self.append(sim)

    def append(self, sim) -> None:
        stream = self.stream
        stream.append_particles(sim.steps, sim.time_s, sim.pos, sim.vel, sim.omg)
        root = stream.file
        particles = root["particles/all"]
        if "parked" not in particles:
            _like_position(particles.create_group("parked"), particles, (sim.particle_count,), np.uint8, "1")
        _append(particles["parked/value"], sim.parked.astype(np.uint8))
        for name, (corners, triangles) in _placed(sim):
            wall = root.require_group(f"walls/{name}")
            if "position" not in wall:
                element = wall.create_group("position")
                _extendable(element, "value", corners.shape, np.float64, "m")
                _extendable(element, "time", (), np.float64, "s")
                _extendable(element, "step", (), np.int64, "1")
                wall.create_dataset("triangles", data=triangles)
            element = wall["position"]
            for key, value in (("value", corners), ("time", sim.time_s), ("step", sim.steps)):
                _append(element[key], value)
        root.flush()
        self.last_step = sim.steps

    def discard(self) -> None:
        self.stream.discard()


def _like_position(element: h5py.Group, particles: h5py.Group, frame_shape, dtype, units: str) -> None:
    """An extendable time-dependent element sampled with `position` (its time and step linked)."""
    _extendable(element, "value", frame_shape, dtype, units)
    element["time"], element["step"] = particles["position/time"], particles["position/step"]


def write_kind_files(out_dir: Path, summary: dict, outcome, frames: KindFrames | None = None) -> dict[str, str]:
    """Write result.h5 (completing `frames`' file where there are frames), the ParaView
    files (with frames), the kind's plots, then result.json; {artifact: path relative to
    out_dir}, the keys runout.writers.write_all gives the column's files."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / RESULT_JSON).unlink(missing_ok=True)  # an earlier attempt's must not vouch for these files
    artifacts = {"result_h5": RESULT_H5}
    if frames is None:
        atomic_write(out_dir / RESULT_H5, lambda path: _write_h5(path, summary, outcome))
    else:
        try:
            frames.finish(outcome.sim)
            _write_contents(frames.stream.file, summary, outcome, streamed=True)
            frames.stream.close()
            move_into_place(frames.stream.path, out_dir / RESULT_H5)
        except BaseException:
            frames.discard()
            raise
        artifacts["paraview_pvd"] = write_kind_paraview(out_dir / RESULT_H5, out_dir)
    from .kind_plots import write_kind_plots

    for relative in write_kind_plots(out_dir, summary, outcome.sim):
        artifacts[f"plot_{Path(relative).stem}"] = relative
    write_result_json(out_dir / RESULT_JSON, summary)
    artifacts["result_json"] = RESULT_JSON
    return artifacts


def _write_h5(path: Path, summary: dict, outcome) -> None:
    with h5py.File(path, "w") as root:
        _write_contents(root, summary, outcome, streamed=False)


def _write_contents(root: h5py.File, summary: dict, outcome, *, streamed: bool) -> None:
    """Everything but the frames (which a KindFrames stream already wrote when `streamed`;
    else the final state as the one frame)."""
    sim = outcome.sim
    block = next(summary[name] for name in ("heap", "discharge", "drum", "equipment") if summary.get(name))
    _write_h5md_header(root)
    root.attrs["request"] = json.dumps(summary["request"])
    root.attrs["summary"] = dumps_json(summary)
    root.attrs["description"] = (f"runout {summary['scene_kind']} run: the final state"
                                 + (" and its frames" if streamed else "") + ", the series and the walls")
    obs = root.create_group("observables")
    time_s = np.asarray(block.get("time_s", []), dtype=np.float64)
    for key, (name, unit) in SERIES.items():
        if key in block and len(block[key]) == len(time_s):
            group = obs.create_group(name)
            set_units(group.create_dataset("time", data=time_s), "s")
            set_units(group.create_dataset("value", data=np.asarray(block[key], dtype=np.float64)), unit)
    parts = root.require_group("particles/all")
    if not streamed:
        first = None
        for name, data, unit in (("position", sim.pos, "m"), ("velocity", sim.vel, "m s-1")):
            group = parts.create_group(name)
            set_units(group.create_dataset("value", data=np.asarray(data)[None], compression="gzip"), unit)
            if first is None:
                set_units(group.create_dataset("time", data=np.array([sim.time_s])), "s")
                set_units(group.create_dataset("step", data=np.array([sim.steps], dtype=np.int64)), "1")
                first = group
            else:
                group["time"], group["step"] = first["time"], first["step"]
        parked = parts.create_group("parked")
        parked.create_dataset("value", data=sim.parked.astype(np.uint8)[None])
        parked["time"], parked["step"] = first["time"], first["step"]
    set_units(parts.create_dataset("radius", data=sim.rad), "m")
    set_units(parts.create_dataset("mass", data=sim.mass), "kg")
    walls = root.require_group("walls")
    for mesh, (vertices, triangles) in _placed(sim):
        group = walls.require_group(mesh)
        set_units(group.create_dataset("vertices", data=vertices), "m")
        if "triangles" not in group:
            group.create_dataset("triangles", data=triangles)
    _write_arrays(root, outcome.arrays)


ARRAY_UNITS = (("_m_s", "m s-1"), ("_n_m", "N m"), ("_m", "m"), ("_s", "s"), ("_n", "N"))


def _write_arrays(root, arrays: dict) -> None:
    """A kind's arrays (engine.scenes.base.SceneKind.arrays) at their groups, each with its
    unit by the end of its name."""
    for path, named in arrays.items():
        group = root.require_group(path)
        for name, data in named.items():
            dataset = group.create_dataset(name, data=np.asarray(data, dtype=np.float64))
            unit = next((u for suffix, u in ARRAY_UNITS if name.endswith(suffix)), None)
            if unit is not None:
                set_units(dataset, unit)


def _placed(sim):
    """Each mesh wall's triangles where they are now: (name, (vertices (3T, 3), triangles (T, 3)))."""
    state = sim.mesh
    for k, name in enumerate(state.names):
        corners = state.tri[state.tri_mesh == k].reshape(-1, 3)
        yield name, (corners, np.arange(len(corners), dtype=np.int64).reshape(-1, 3))


def write_kind_paraview(result_h5: Path, out_dir: Path) -> str:
    """paraview/particles_*.vtp, walls_*.vtp and scene.pvd (last) from result.h5's frames,
    read one at a time; the .pvd's path relative to out_dir."""
    from .vtk import FRAME_PATTERN, PARAVIEW_DIR, collection_pvd, frame_vtp, mesh_walls_vtp

    folder = Path(out_dir) / PARAVIEW_DIR
    with h5py.File(result_h5, "r") as root:
        parts = root["particles/all"]
        times, steps = parts["position/time"][()], parts["position/step"][()]
        radius = parts["radius"][()]
        walls = []  # (wall_id, name, its position group, {step: its frame})
        for k, name in enumerate(root["walls"]):
            element = root["walls"][name].get("position")
            if element is not None:
                walls.append((k, name, element, {int(s): j for j, s in enumerate(element["step"][()])}))
        entries = []
        for i, step in enumerate(steps.tolist()):
            particle_file, wall_file = FRAME_PATTERN.format(index=i), WALLS_PATTERN.format(index=i)
            atomic_write_bytes(folder / particle_file, frame_vtp(
                parts["position/value"][i], parts["velocity/value"][i], parts["angular_velocity/value"][i],
                radius, {"parked": parts["parked/value"][i]}))
            standing = [(k, name, element["value"][at[step]]) for k, name, element, at in walls if step in at]
            atomic_write_bytes(folder / wall_file, mesh_walls_vtp(standing))
            entries += [(times[i], particle_file, (0, "particles")), (times[i], wall_file, (1, "walls"))]
    atomic_write_bytes(folder / PARAVIEW_INDEX, collection_pvd(
        [t for t, _, _ in entries], [f for _, f, _ in entries], [b for _, _, b in entries]))
    return f"{PARAVIEW_DIR}/{PARAVIEW_INDEX}"
