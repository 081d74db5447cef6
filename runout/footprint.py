"""What a request will store and how much memory its worker will need, before it runs.

Counted from the request alone, with integer arithmetic (no array is allocated, so an
absurd grid or output interval costs nothing to refuse): output frames from the output
interval, field grid points from the grid spacing, trajectory frames times particles,
profile bins times frames. Bytes are upper bounds: result.h5 is counted uncompressed
(gzip usually makes field grids 10-50x smaller, since most nodes are empty), the
ParaView frames as their base64 payload. Memory is the worker's peak: the process
itself, the engine's per-particle arrays, and one frame of each streamed output
(frames go to disk as they come: runout.writers.h5frames), plus the small per-frame
series kept to the end. docs/reliability.md compares these with measured runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from api_schemas.request import SimulationRequest
from engine.kernels import features_of

from .cores import engine_threads, threaded_kernel
from .plan import Plan, scene_laws

# -- measured constants (docs/reliability.md) -------------------------------------------
#: A worker process with numba, h5py and matplotlib loaded, running a tiny scene: 257 MB
#: peak RSS measured (`/usr/bin/time -v runout run`); rounded up.
PROCESS_BASE_BYTES = 384 * 2**20
#: Engine state per particle without springs (positions, velocities, forces, 16 neighbour
#: slots with their row index and flags, cell list): 449 B measured in a frictionless scene
#: (engine.simulation.Simulation.array_bytes, N = 1e4 box); rounded up.
ENGINE_BYTES_PER_PARTICLE = 640
#: Each column of a contact's history row (three a friction mode the scene compiles in:
#: engine.kernels.Features.history_width) costs the 16 neighbour slots' springs and their
#: rebuild copy, and the walls' (five in the box): 296 B measured (3,113 B with all three
#: modes, 1,337 B sliding alone); rounded up, so that the seed's law counts 4,096 B as before.
SPRING_COLUMN_BYTES_PER_PARTICLE = 384
#: The threaded kernel's incoming-pair index and pair slots (an int32 and 6 float64 a
#: neighbour slot, and the index start): 840 B/particle measured (904 B with the
#: int64 index before slot_of) beside the serial kernel's arrays; rounded up. A slot's
#: torque (3 of the 6 float64) is stored only where a friction mode is on: a frictionless
#: scene's threaded arrays are 456 B/particle, counted THREADED_TORQUE_BYTES_PER_PARTICLE less.
THREADED_BYTES_PER_PARTICLE = 1024
THREADED_TORQUE_BYTES_PER_PARTICLE = 448
#: Working set per field grid point while one frame is coarse-grained, masked for the peak
#: table and written (deposits, velocities, masks, temporaries): 16 float64.
FIELD_WORK_BYTES_PER_POINT = 16 * 8
#: One ParaView frame: radius, velocity, angular velocity, position, two int64 cell arrays
#: (12 x 8 bytes a particle) in base64 (4/3), plus the XML around them.
VTK_BYTES_PER_PARTICLE = 128
VTK_FRAME_OVERHEAD_BYTES = 2048
#: One ParaView field frame (.vti): density, v_y, v_z (3 float64 a grid node) in base64.
VTI_BYTES_PER_POINT = 32
#: Small series kept in memory and in result.json per output frame (time, step, run-out,
#: front, furthest, three energies, as Python floats and as JSON text).
SERIES_BYTES_PER_FRAME = 512
#: The four PNG plots (0.36 MB measured for the seed's case) and result.json's fixed part.
FIXED_OUTPUT_BYTES = 2 * 2**20
FLOAT = 8


@dataclass(frozen=True)
class Footprint:
    """Counts and byte estimates; every *_bytes is an upper bound."""

    #: The figures a job's `cost` publishes (service.cost.CostEstimate.as_dict).
    PUBLISHED: ClassVar[tuple[str, ...]] = ("output_bytes", "worker_memory_bytes", "output_frames",
                                            "field_grid_points", "trajectory_frames")

    output_frames: int  # output stops of the collapse (run-out, profiles, fields)
    field_grid_points: int  # Ny x Nz, 0 when no fields are computed
    field_frames_stored: int
    trajectory_frames: int
    profile_bins: int
    output_bytes_by_part: dict
    output_bytes: int
    worker_memory_bytes: int



def stops(period_s: float, dt_s: float, total_steps: int) -> int:
    """How many output stops `engine.column.output_steps` makes, without building them."""
    period = max(1, int(round(period_s / dt_s)))
    return total_steps // period + 2  # 0, every period, and the end (at most one more)


def grid_points(request: SimulationRequest) -> int:
    """Nodes of the field grid (as coarse_grain.default_grid lays them), 0 if not computed."""
    if not request.computes_fields:
        return 0
    channel = request.scene.channel
    spacing = request.field_grid().spacing_m
    ny = math.ceil(channel.length_m / spacing - 1e-9) + 1
    nz = math.ceil(channel.height_m / spacing - 1e-9) + 1
    return ny * nz


def threaded_run(particle_count: int) -> bool:
    """Whether a run of this many particles steps with the threaded kernel (runout.cores)."""
    return threaded_kernel(particle_count, engine_threads(particle_count))


def engine_bytes_per_particle(request: SimulationRequest, threaded: bool) -> int:
    """The engine's arrays a particle, bounded: the springs of the friction modes the
    request's laws use only (a frictionless scene stores none, nor slot torques)."""
    width = features_of(*scene_laws(request)).history_width
    threaded_bytes = THREADED_BYTES_PER_PARTICLE - (0 if width else THREADED_TORQUE_BYTES_PER_PARTICLE)
    return ENGINE_BYTES_PER_PARTICLE + SPRING_COLUMN_BYTES_PER_PARTICLE * width + (threaded_bytes if threaded else 0)


def footprint(request: SimulationRequest, the_plan: Plan) -> Footprint:
    """Bytes stored and worker memory of the request's main run (companion and ensemble
    runs store nothing and run one after another in the same memory)."""
    n = the_plan.particle_count
    total = the_plan.collapse_steps
    frames = stops(request.run.output_interval_s, the_plan.dt_s, total)
    points = grid_points(request)
    field_frames = frames if "fields" in request.outputs else 0
    traj_interval = request.trajectory_interval_s()
    traj_frames = stops(traj_interval, the_plan.dt_s, total) if traj_interval is not None else 0
    bins = 0
    if "profiles" in request.outputs:
        bins = math.ceil(request.scene.channel.length_m / request.profile_bin_width_m() - 1e-9) + 1
    parts = {
        "fields": field_frames * (3 * points + 1) * FLOAT,
        "trajectories": traj_frames * (9 * n * FLOAT + 2 * FLOAT) + 2 * n * FLOAT,
        "paraview": traj_frames * (VTK_BYTES_PER_PARTICLE * n + VTK_FRAME_OVERHEAD_BYTES)
        + field_frames * (VTI_BYTES_PER_POINT * points + VTK_FRAME_OVERHEAD_BYTES),
        "profiles": frames * bins * FLOAT,
        "series": frames * SERIES_BYTES_PER_FRAME,
        "fixed": FIXED_OUTPUT_BYTES,
    }
    one_trajectory_frame = (9 * FLOAT + 4 * VTK_BYTES_PER_PARTICLE) * n if traj_frames else 0
    engine = engine_bytes_per_particle(request, threaded_run(n))
    memory = (PROCESS_BASE_BYTES + engine * n + FIELD_WORK_BYTES_PER_POINT * points
              + one_trajectory_frame + frames * (SERIES_BYTES_PER_FRAME + bins * FLOAT))
    return Footprint(frames, points, field_frames, traj_frames, bins, parts, sum(parts.values()), memory)
