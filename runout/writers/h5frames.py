"""Frames of fields and trajectories appended to the growing result.h5 as they come.

A run's memory must not grow with its number of output frames (issue 10): each field
grid and each particle frame goes into a chunked, extendable dataset of the file that
becomes result.h5, laid out as `runout.writers.h5md` documents, and is dropped from
memory. The file is flushed after every frame, so between appends it is consistent on
disk; `runout.writers.h5md.write_result_h5` later adds everything else and moves it into
place atomically. Until then it carries a temporary name: no reader sees a half file.

A stream pickles as its path and frame counts (checkpoints): unpickling reopens the file
and drops the frames written after the checkpoint, which the resumed run writes again.
Inside `reopened_at(path)` (a job's next attempt) it goes on in a copy at `path` instead,
never in the file an earlier attempt wrote and may still hold.

The file is created when first used (the first frame, on the observers' thread), and h5py
(about 30 ms to import) is imported then: a run's own thread does not wait for either
before its first step.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from runout.record import FieldSeries, TrajectorySeries

#: Field and particle frames of a run, streamed here before they become result.h5 (hidden,
#: never an artifact): the column's (runout.pipeline) and a scene kind's (kind_files).
FRAMES_FILE = ".result.frames.h5"

if TYPE_CHECKING:
    import h5py

#: Frames per chunk of the 1-D time/step axes.
AXIS_CHUNK = 256
#: A frame larger than this is split into h5py's automatic chunks.
MAX_FRAME_CHUNK_BYTES = 4 * 1024 * 1024


def _extendable(group: h5py.Group, name: str, frame_shape: tuple[int, ...], dtype, units: str) -> h5py.Dataset:
    """An empty (0, *frame_shape) dataset that grows along its first axis."""
    from runout.writers.h5md import set_units

    itemsize = np.dtype(dtype).itemsize
    frame_bytes = itemsize * int(np.prod(frame_shape, dtype=np.int64))
    if not frame_shape:
        chunks: tuple[int, ...] | bool = (AXIS_CHUNK,)
    elif frame_bytes <= MAX_FRAME_CHUNK_BYTES:
        chunks = (1, *frame_shape)
    else:
        chunks = True
    options = {"compression": "gzip", "compression_opts": 4, "shuffle": True} if frame_shape else {}
    dataset = group.create_dataset(name, shape=(0, *frame_shape), maxshape=(None, *frame_shape),
                                   dtype=dtype, chunks=chunks, **options)
    set_units(dataset, units)
    return dataset


def _append(dataset: h5py.Dataset, value) -> None:
    n = dataset.shape[0]
    dataset.resize(n + 1, axis=0)
    dataset[n] = value


class FrameStream:
    """The field and particle frames of one run, on disk in the file-to-be result.h5."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.counts = {"fields": 0, "particles": 0}
        self._file: h5py.File | None = None
        self._opened = False  # once closed, a stream stays closed: its file is never made again

    @property
    def file(self) -> h5py.File | None:
        """The open file, created (emptied, if a file of that name is left) on first use;
        None once closed."""
        if not self._opened:
            import h5py

            # The earliest file format on purpose: HDF5 1.10's (libver "v110") would keep
            # the library's memory flatter while appending (+1.2 MB instead of +8.6 MB over
            # 3000 frames), but its superblock marks the file open for writing, so after a
            # killed worker the next attempt could not reopen it to resume (tested).
            self.file = h5py.File(self.path, "w")
        return self._file

    @file.setter
    def file(self, value: h5py.File | None) -> None:
        self._file, self._opened = value, True

    # -- writing --------------------------------------------------------------------
    def append_fields(self, time_s: float, y_m: np.ndarray, z_m: np.ndarray,
                      density_kg_m3: np.ndarray, vy_m_s: np.ndarray, vz_m_s: np.ndarray) -> None:
        from runout.writers.h5md import FIELD_GRIDS

        if "fields" not in self.file:
            group = self.file.create_group("fields")
            group.attrs["ny"], group.attrs["nz"] = len(y_m), len(z_m)
            _extendable(group, "time_s", (), np.float64, "s")
            for name, units in FIELD_GRIDS.items():
                _extendable(group, name, (len(z_m), len(y_m)), np.float64, units)
        group = self.file["fields"]
        _append(group["time_s"], time_s)
        for name, value in (("density_kg_m3", density_kg_m3), ("vy_m_s", vy_m_s), ("vz_m_s", vz_m_s)):
            _append(group[name], value)
        self.counts["fields"] += 1
        self.file.flush()

    def append_particles(self, step: int, time_s: float, position_m: np.ndarray,
                         velocity_m_s: np.ndarray, angular_velocity_rad_s: np.ndarray) -> None:
        from runout.writers.h5md import PARTICLE_SERIES

        n = len(position_m)
        if "particles/all" not in self.file:
            particles = self.file.create_group("particles/all")
            first = None
            for name, (_, units) in PARTICLE_SERIES.items():
                element = particles.create_group(name)
                _extendable(element, "value", (n, 3), np.float64, units)
                if first is None:
                    _extendable(element, "time", (), np.float64, "s")
                    _extendable(element, "step", (), np.int64, "1")
                    first = element
                else:  # H5MD: elements sampled together share time and step
                    element["time"], element["step"] = first["time"], first["step"]
        particles = self.file["particles/all"]
        first = particles["position"]
        _append(first["time"], time_s)
        _append(first["step"], step)
        for name, value in (("position", position_m), ("velocity", velocity_m_s),
                            ("angular_velocity", angular_velocity_rad_s)):
            _append(particles[name]["value"], value)
        self.counts["particles"] += 1
        self.file.flush()

    # -- reading back (lazily: one frame at a time) -----------------------------------
    def field_series(self, y_m: np.ndarray, z_m: np.ndarray) -> FieldSeries | None:
        if "fields" not in self.file:
            return None
        group = self.file["fields"]
        return FieldSeries(np.asarray(y_m), np.asarray(z_m), group["time_s"][()],
                           group["density_kg_m3"], group["vy_m_s"], group["vz_m_s"])

    def trajectory_series(self, radius_m: np.ndarray, mass_kg: np.ndarray) -> TrajectorySeries | None:
        if "particles/all" not in self.file:
            return None
        p = self.file["particles/all"]
        return TrajectorySeries(p["position/step"][()], p["position/time"][()], p["position/value"],
                                p["velocity/value"], p["angular_velocity/value"],
                                np.asarray(radius_m), np.asarray(mass_kg))

    # -- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        if self._file is not None:
            self._file.close()
        self.file = None

    def discard(self) -> None:
        """Close and remove the file (the run failed: nothing of it may remain)."""
        self.close()
        self.path.unlink(missing_ok=True)

    def __getstate__(self) -> dict:
        if self.file is not None:  # made now if no frame came yet: the unpickled stream reopens it
            self.file.flush()
        return {"path": str(self.path), "counts": dict(self.counts)}

    def __setstate__(self, state: dict) -> None:
        recorded = Path(state["path"])
        target = _REOPEN_AT.get()
        self.path = recorded if target is None else Path(target)
        self.counts = dict(state["counts"])
        import h5py

        if self.path != recorded:  # another attempt's file: go on in a copy of it (reopened_at)
            _copy(recorded, self.path)
        self.file = h5py.File(self.path, "r+")  # raises if gone or torn: the checkpoint is void
        try:
            self._truncate()
        except BaseException:
            self.close()
            raise

    def _truncate(self) -> None:
        """Drop frames written after the checkpoint this stream was restored from; a file
        with fewer frames than the checkpoint counted is no continuation of it (raises)."""
        from runout.writers.h5md import FIELD_GRIDS, PARTICLE_SERIES

        def cut(dataset, count: int) -> None:
            if dataset.shape[0] < count:
                raise ValueError(f"{self.path}: {dataset.name} has {dataset.shape[0]} frames, "
                                 f"the checkpoint counted {count}")
            dataset.resize(count, axis=0)

        if "fields" in self.file:
            group = self.file["fields"]
            for name in ("time_s", *FIELD_GRIDS):
                cut(group[name], self.counts["fields"])
        if "particles/all" in self.file:
            particles = self.file["particles/all"]
            for name in PARTICLE_SERIES:
                cut(particles[name]["value"], self.counts["particles"])
            for axis in ("time", "step"):
                cut(particles["position"][axis], self.counts["particles"])


# Where streams unpickled inside `reopened_at` go on (None: the path they were pickled with).
_REOPEN_AT: contextvars.ContextVar[Path | None] = contextvars.ContextVar("frames_reopen_at", default=None)


@contextlib.contextmanager
def reopened_at(path: str | os.PathLike):
    """Streams unpickled inside this block go on in `path`: a copy of the file they were
    pickled with (what the previous attempt of a job wrote), made when it is another file,
    so that the attempt that resumes never opens, locks or changes a file an earlier attempt
    may still hold (one that stalled past its lease and woke up). A stream is resumed by
    one attempt at a time, so one path serves every stream a checkpoint holds (one: the
    main run's)."""
    token = _REOPEN_AT.set(Path(path))
    try:
        yield
    finally:
        _REOPEN_AT.reset(token)


def _copy(source: Path, target: Path) -> None:
    """`source`'s bytes at `target`, complete or not at all (plain reads: an HDF5 lock on
    `source`, advisory, does not stand in the way)."""
    partial = target.with_name(target.name + ".copying")
    try:
        shutil.copyfile(source, partial)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
