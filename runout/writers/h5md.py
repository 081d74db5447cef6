"""result.h5: one HDF5 file per run, laid out after the H5MD 1.1 conventions.

Layout (every dataset carries a `units` attribute, and the H5MD `unit` attribute when it
has a dimension):

    /                       attrs: request (JSON), summary (JSON)
    /h5md                   attrs: version = [1, 1]
    /h5md/creator           attrs: name = "runout", version
    /h5md/author            attrs: name = "runout service"
    /observables/<name>/{time, value}    run-out, front, furthest, energies (T,);
                                         all `time` datasets are hard links to one
    /particles/all/{position, velocity, angular_velocity}/{step, time, value (S,N,3)}
                                         (step and time hard-linked to position's)
    /particles/all/{radius, mass} (N,)   time-independent
    /particles/all/box      attrs: dimension = 3, boundary = ["none"]*3; edges (3,) = the
                            channel's (width, length, height) from request scene.channel
    /fields/{time_s, z_m, y_m, density_kg_m3, vy_m_s, vz_m_s (T,Nz,Ny)}  dimension scales
    /profiles/{time_s, y_m, height_m (T,B)}                             dimension scales

Groups exist only for the outputs the run produced (trajectories, fields, profiles). Big
arrays are gzip-compressed in per-frame chunks. `read_result_h5` rebuilds the RunRecord
with plain h5py, which is also how external tools are expected to read the file.
"""

from __future__ import annotations

import json
import os
from importlib import metadata
from pathlib import Path

import h5py
import numpy as np

from runout.record import (
    ENERGY_OBSERVABLES,
    FieldSeries,
    ProfileSeries,
    RunRecord,
    TrajectorySeries,
)
from runout.writers.atomic import atomic_write, move_into_place
from runout.writers.jsonable import dumps_json

H5MD_VERSION = (1, 1)
CREATOR_NAME = "runout"
AUTHOR_NAME = "runout service"
DIMENSIONLESS = "1"

#: Arrays with at least this many elements are gzip-compressed.
COMPRESS_MIN_ELEMENTS = 4096
#: Per-frame chunks up to this size; larger frames get h5py's automatic chunking.
MAX_FRAME_CHUNK_BYTES = 4 * 1024 * 1024

#: Observable name in the file -> (RunRecord attribute, units).
_TRACKED_OBSERVABLES = {
    "runout_m": ("runout_m", "m"),
    "front_m": ("front_m", "m"),
    "furthest_m": ("furthest_m", "m"),
}
#: Particle time series in the file -> (TrajectorySeries attribute, units).
PARTICLE_SERIES = {
    "position": ("position_m", "m"),
    "velocity": ("velocity_m_s", "m/s"),
    "angular_velocity": ("angular_velocity_rad_s", "rad/s"),
}
FIELD_GRIDS = {"density_kg_m3": "kg/m^3", "vy_m_s": "m/s", "vz_m_s": "m/s"}


def creator_version() -> str:
    """The installed runout version (falls back to the source tree's version)."""
    try:
        return metadata.version("runout")
    except metadata.PackageNotFoundError:
        return "0.1.0"


def _storage_options(array: np.ndarray) -> dict:
    """gzip + shuffle in per-frame chunks for big arrays; contiguous for small ones."""
    if array.size < COMPRESS_MIN_ELEMENTS:
        return {}
    chunks: tuple[int, ...] | bool = True
    if array.ndim >= 2 and array[0].nbytes <= MAX_FRAME_CHUNK_BYTES:
        chunks = (1, *array.shape[1:])
    return {"chunks": chunks, "compression": "gzip", "compression_opts": 4, "shuffle": True}


def _dataset(group: h5py.Group, name: str, data, units: str) -> h5py.Dataset:
    """Create `group[name]` from `data` with its units attribute(s)."""
    array = np.asarray(data)
    return set_units(group.create_dataset(name, data=array, **_storage_options(array)), units)


def set_units(dataset: h5py.Dataset, units: str) -> h5py.Dataset:
    """The `units` attribute, and H5MD 1.1's `unit` where there is a dimension."""
    dataset.attrs["units"] = units
    if units != DIMENSIONLESS:
        dataset.attrs["unit"] = units
    return dataset


def _time_series(
    parent: h5py.Group,
    name: str,
    value,
    units: str,
    *,
    time_s=None,
    step=None,
    like: h5py.Group | None = None,
) -> h5py.Group:
    """An H5MD time-dependent element: a group with `value`, `time` and optional `step`.

    With `like`, the element shares that element's `time` (and `step`) through hard
    links, as H5MD allows for elements sampled at the same times.
    """
    element = parent.create_group(name)
    _dataset(element, "value", value, units)
    if like is not None:
        for axis in ("time", "step"):
            if axis in like:
                element[axis] = like[axis]
        return element
    _dataset(element, "time", time_s, "s")
    if step is not None:
        _dataset(element, "step", step, DIMENSIONLESS)
    return element


def _write_h5md_header(root: h5py.File) -> None:
    """The mandatory H5MD metadata group."""
    h5md = root.create_group("h5md")
    h5md.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
    creator = h5md.create_group("creator")
    creator.attrs["name"] = CREATOR_NAME
    creator.attrs["version"] = creator_version()
    author = h5md.create_group("author")
    author.attrs["name"] = AUTHOR_NAME


def _write_observables(root: h5py.File, record: RunRecord) -> None:
    """Run-out, fronts and energies as time series sharing one `time` dataset."""
    observables = root.create_group("observables")
    first = _time_series(observables, "runout_m", record.runout_m, "m", time_s=record.times_s,
                         step=record.steps)
    for name, (attribute, units) in _TRACKED_OBSERVABLES.items():
        if name != "runout_m":
            _time_series(observables, name, getattr(record, attribute), units, like=first)
    for key, values in record.energies.items():
        _time_series(observables, ENERGY_OBSERVABLES[key], values, "J", like=first)


def channel_edges_m(channel: dict | None) -> np.ndarray | None:
    """The channel's (width, length, height) along (x, y, z), if the request has them."""
    try:
        return np.array(
            [channel["width_m"], channel["length_m"], channel["height_m"]], dtype=np.float64
        )
    except (KeyError, TypeError):
        return None


def _write_particles(
    root: h5py.File, trajectories: TrajectorySeries, channel: dict | None
) -> None:
    """The H5MD particle group `all` with its box, time series and fixed properties.

    Time series a FrameStream already appended to this file are kept as they are."""
    streamed = "particles/all" in root
    particles = root.require_group("particles/all")
    box = particles.create_group("box")
    box.attrs["dimension"] = np.int32(3)
    box.attrs["boundary"] = np.array(["none"] * 3, dtype=h5py.string_dtype())
    edges = channel_edges_m(channel)
    if edges is not None:
        _dataset(box, "edges", edges, "m")
    first = None
    for name, (attribute, units) in PARTICLE_SERIES.items():
        if streamed:
            break
        element = _time_series(
            particles,
            name,
            getattr(trajectories, attribute),
            units,
            time_s=trajectories.time_s,
            step=trajectories.step,
            like=first,
        )
        first = first or element
    _dataset(particles, "radius", trajectories.radius_m, "m")
    _dataset(particles, "mass", trajectories.mass_kg, "kg")


def _scale(group: h5py.Group, name: str, data, units: str) -> h5py.Dataset:
    """A 1-D axis dataset registered as an HDF5 dimension scale."""
    axis = _dataset(group, name, data, units)
    axis.make_scale(name)
    return axis


def _attach(dataset: h5py.Dataset, axes: list[h5py.Dataset]) -> None:
    """Attach one dimension scale per dimension of `dataset`, labelled with its name."""
    for dimension, axis in zip(dataset.dims, axes, strict=True):
        dimension.attach_scale(axis)
        dimension.label = axis.name.rsplit("/", 1)[-1]


def _write_fields(root: h5py.File, fields: FieldSeries) -> None:
    """Coarse-grained grids (T, Nz, Ny) with time, z and y as dimension scales.

    Grids and times a FrameStream already appended to this file are kept as they are."""
    streamed = "fields" in root
    group = root.require_group("fields")
    if streamed:
        group["time_s"].make_scale("time_s")
        time_axis = group["time_s"]
    else:
        time_axis = _scale(group, "time_s", fields.times_s, "s")
    axes = [time_axis, _scale(group, "z_m", fields.z_m, "m"), _scale(group, "y_m", fields.y_m, "m")]
    for name, units in FIELD_GRIDS.items():
        grid = group[name] if streamed else _dataset(group, name, getattr(fields, name), units)
        _attach(grid, axes)


def _write_profiles(root: h5py.File, profiles: ProfileSeries, times_s: np.ndarray) -> None:
    """Free-surface heights (T, B) with time and y as dimension scales."""
    group = root.create_group("profiles")
    axes = [_scale(group, "time_s", times_s, "s"), _scale(group, "y_m", profiles.y_m, "m")]
    _attach(_dataset(group, "height_m", profiles.height_m, "m"), axes)


def _write_record(path: Path, record: RunRecord) -> None:
    with h5py.File(path, "w") as root:
        _write_contents(root, record)


def _write_contents(root: h5py.File, record: RunRecord) -> None:
    root.attrs["request"] = dumps_json(record.request)
    root.attrs["summary"] = dumps_json(record.summary)
    _write_h5md_header(root)
    _write_observables(root, record)
    if record.trajectories is not None:
        _write_particles(root, record.trajectories, record.channel)
    if record.fields is not None:
        _write_fields(root, record.fields)
    if record.profiles is not None:
        _write_profiles(root, record.profiles, record.times_s)


def write_result_h5(path: str | os.PathLike, record: RunRecord) -> Path:
    """Validate `record` and write it atomically to `path` as H5MD-style HDF5.

    When the record's frames were streamed (`record.frames`, a FrameStream), the rest is
    added to that file, which then moves into place: nothing big is held or copied."""
    record.validate()
    stream = record.frames
    if stream is None:
        return atomic_write(path, lambda temp: _write_record(temp, record))
    target = Path(path)
    try:
        _write_contents(stream.file, record)
        stream.close()
        move_into_place(stream.path, target)
    except BaseException:
        stream.discard()
        raise
    return target


def _read_trajectories(particles: h5py.Group) -> TrajectorySeries:
    series = {
        attribute: particles[name]["value"][()]
        for name, (attribute, _) in PARTICLE_SERIES.items()
    }
    return TrajectorySeries(
        step=particles["position/step"][()],
        time_s=particles["position/time"][()],
        radius_m=particles["radius"][()],
        mass_kg=particles["mass"][()],
        **series,
    )


def _read_fields(group: h5py.Group) -> FieldSeries:
    return FieldSeries(
        y_m=group["y_m"][()],
        z_m=group["z_m"][()],
        times_s=group["time_s"][()],
        **{name: group[name][()] for name in FIELD_GRIDS},
    )


def read_result_h5(path: str | os.PathLike) -> RunRecord:
    """Rebuild the RunRecord stored in a result.h5 with plain h5py."""
    with h5py.File(path, "r") as root:
        observables = root["observables"]
        tracked = {
            attribute: observables[name]["value"][()]
            for name, (attribute, _) in _TRACKED_OBSERVABLES.items()
        }
        energies = {
            key: observables[name]["value"][()]
            for key, name in ENERGY_OBSERVABLES.items()
            if name in observables
        }
        profiles = None
        if "profiles" in root:
            profiles = ProfileSeries(
                y_m=root["profiles/y_m"][()], height_m=root["profiles/height_m"][()]
            )
        return RunRecord(
            request=json.loads(root.attrs["request"]),
            summary=json.loads(root.attrs["summary"]),
            times_s=observables["runout_m/time"][()],
            steps=observables["runout_m/step"][()] if "step" in observables["runout_m"] else None,
            energies=energies,
            profiles=profiles,
            fields=_read_fields(root["fields"]) if "fields" in root else None,
            trajectories=(
                _read_trajectories(root["particles/all"]) if "particles" in root else None
            ),
            **tracked,
        )
