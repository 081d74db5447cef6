"""ParaView frames written while the run goes on, not all at its end.

The observers' helper thread makes each field frame (and particle frame) beside the step
loop, on the free core; writing its .vti (.vtp) there too takes that work off the end of
the run, where it stood between the last step and the answer: 62 field frames of the seed's
case, 0.13 s of a 4 s run (docs/benchmarks.md section p), and for a large scene with many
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


def _f8(array) -> np.ndarray:
    return np.array(array, dtype="<f8")


class ParaViewAhead:
    """The field and particle frames of one run, written to the staging folder as they come.

    `fields`: (y_m, z_m, x_m, peak_min_density_kg_m3) of the field frames, or None;
    `radius_m`: the particles' radii for particle frames, or None. Appends come from one
    thread (the observers' helper), in frame order."""

    def __init__(self, out_dir: str | os.PathLike, *, fields: tuple | None = None,
                 radius_m: np.ndarray | None = None):
        self.out = Path(out_dir)
        self.stage = self.out / STAGE_DIR
        remove_stage(self.out)  # a crashed attempt's frames are not this run's
        self.grid = None
        if fields is not None:
            y_m, z_m, x_m, mask = fields
            self.grid = (_f8(y_m), _f8(z_m), float(x_m), None if mask is None else float(mask))
        self.radius_m = None if radius_m is None else _f8(radius_m)
        self.times = {"fields": [], "particles": []}

    def append_fields(self, time_s: float, density_kg_m3, vy_m_s, vz_m_s) -> None:
        y_m, z_m, x_m, mask = self.grid
        index = len(self.times["fields"])
        data = field_frame_vti(y_m, z_m, x_m, float(time_s), mask,
                               {"density_kg_m3": density_kg_m3, "vy_m_s": vy_m_s, "vz_m_s": vz_m_s})
        atomic_write_bytes(self.stage / FIELD_PATTERN.format(index=index), data)
        self.times["fields"].append(float(time_s))

    def append_particles(self, time_s: float, position_m, velocity_m_s, angular_velocity_rad_s) -> None:
        index = len(self.times["particles"])
        data = frame_vtp(position_m, velocity_m_s, angular_velocity_rad_s, self.radius_m)
        atomic_write_bytes(self.stage / FRAME_PATTERN.format(index=index), data)
        self.times["particles"].append(float(time_s))

    def adopt_fields(self, out_dir, times_s, y_m, z_m, x_m: float, mask: float | None) -> list[str] | None:
        """Move the staged field frames into out_dir/paraview/ if they are those of this
        series: their names there, else None."""
        if self.grid is None:
            return None
        same = (np.array_equal(self.grid[0], _f8(y_m)) and np.array_equal(self.grid[1], _f8(z_m))
                and self.grid[2] == float(x_m) and self.grid[3] == (None if mask is None else float(mask)))
        return self._adopt(out_dir, "fields", FIELD_PATTERN, times_s) if same else None

    def adopt_particles(self, out_dir, times_s, radius_m) -> list[str] | None:
        """As adopt_fields, for the particle frames of these radii."""
        if self.radius_m is None or not np.array_equal(self.radius_m, _f8(radius_m)):
            return None
        return self._adopt(out_dir, "particles", FRAME_PATTERN, times_s)

    def _adopt(self, out_dir, kind: str, pattern: str, times_s) -> list[str] | None:
        staged = self.times[kind]
        if not staged or not np.array_equal(np.array(staged, dtype="<f8"), _f8(times_s)):
            return None
        names = [pattern.format(index=i) for i in range(len(staged))]
        if not all((self.stage / name).is_file() for name in names):
            return None
        move_flushed_into(Path(out_dir) / PARAVIEW_DIR, names, self.stage)
        self.times[kind] = []
        return names
