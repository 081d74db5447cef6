"""ParaView frames written while the run goes on, not all at its end.

The observers' helper thread makes each field frame (and particle frame) beside the step
loop, on the free core; writing its .vti (.vtp) there too takes that work off the end of
the run, where it stood between the last step and the answer: 62 field frames of the seed's
case, 0.13 s of a 4 s run
(docs/benchmarks.md, "Why the product path is as it is: ParaView frames written as they come"),
and for a large scene with many
particle frames far more. HOOMD's writers work the same way, fired by the output trigger.

The frames go to a staging folder beside the results (`STAGE_DIR`), each written
atomically. At the end `runout.writers.vtk.write_paraview` asks `adopt` for a series: where
the staged frames are exactly the files it would write (the same frames at the same times,
from the same grid, plane and mask, or the same radii), they are moved into `paraview/`,
one rename each; otherwise (a run resumed from a checkpoint, which stages nothing, or any
mismatch) every frame is written from the stored series as before. Either way the files
are byte for byte those of writing at the end (tests/writers/test_vtk_ahead.py). A failed
run's staged frames are removed with its other partial files.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from runout.writers.atomic import atomic_write_bytes, move_flushed_into
from runout.writers.vtk import (
    FIELD_PATTERN,
    FRAME_PATTERN,
    PARAVIEW_DIR,
    STAGE_DIR,
    field_frame_vti,
    frame_vtp,
    remove_stage,
)


def _key(parts) -> tuple:
    """What a series' frames are made from besides their arrays (a grid, a plane, a mask,
    the radii), comparable with ==: an array as its float64 bytes, a number as a float."""
    return tuple(np.asarray(x, dtype="<f8").tobytes() if hasattr(x, "__len__")
                 else None if x is None else float(x) for x in parts)


class ParaViewAhead:
    """The field and particle frames of one run, written to the staging folder as they come.

    `fields`: (y_m, z_m, x_m, peak_min_density_kg_m3) of the field frames, or None;
    `radius_m`: the particles' radii for particle frames, or None. Appends come from one
    thread (the observers' helper), in frame order."""

    def __init__(self, out_dir: str | os.PathLike, *, fields: tuple | None = None,
                 radius_m: np.ndarray | None = None):
        self.stage = Path(out_dir) / STAGE_DIR
        remove_stage(out_dir)  # a crashed attempt's frames are not this run's
        self.fields = None if fields is None else (np.array(fields[0], dtype="<f8"),
                                                   np.array(fields[1], dtype="<f8"), *fields[2:])
        self.radius_m = None if radius_m is None else np.array(radius_m, dtype="<f8")
        self.keys = {"fields": None if fields is None else _key(fields),
                     "particles": None if radius_m is None else _key((radius_m,))}
        self.times = {"fields": [], "particles": []}

    def append_fields(self, time_s: float, density_kg_m3, vy_m_s, vz_m_s) -> None:
        y_m, z_m, x_m, mask = self.fields
        data = field_frame_vti(y_m, z_m, x_m, float(time_s), mask,
                               {"density_kg_m3": density_kg_m3, "vy_m_s": vy_m_s, "vz_m_s": vz_m_s})
        self._stage("fields", FIELD_PATTERN, time_s, data)

    def append_particles(self, time_s: float, position_m, velocity_m_s, angular_velocity_rad_s) -> None:
        self._stage("particles", FRAME_PATTERN,
                    time_s, frame_vtp(position_m, velocity_m_s, angular_velocity_rad_s, self.radius_m))

    def _stage(self, kind: str, pattern: str, time_s: float, data: bytes) -> None:
        atomic_write_bytes(self.stage / pattern.format(index=len(self.times[kind])), data)
        self.times[kind].append(float(time_s))

    def adopt(self, out_dir, kind: str, times_s, made_from: tuple) -> list[str] | None:
        """Move the staged frames of `kind` ("fields" or "particles") into out_dir/paraview/
        if they are those of this series (the same times, and `made_from` the same as the
        `fields` or `radius_m` they were made from): their names there, else None."""
        staged = self.times[kind]
        if not staged or self.keys[kind] != _key(made_from) \
                or not np.array_equal(np.array(staged, dtype="<f8"), np.asarray(times_s, dtype="<f8")):
            return None
        pattern = FIELD_PATTERN if kind == "fields" else FRAME_PATTERN
        names = [pattern.format(index=i) for i in range(len(staged))]
        if not all((self.stage / name).is_file() for name in names):
            return None
        move_flushed_into(Path(out_dir) / PARAVIEW_DIR, names, self.stage)
        self.times[kind] = []
        return names
