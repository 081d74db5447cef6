"""result.h5: one HDF5 file per run, laid out after the H5MD 1.1 conventions.

Layout (every group and dataset carries a `description` attribute; every dataset with a
physical dimension carries H5MD's `unit`, a fixed-length ASCII string in the units
module's syntax: `m`, `s`, `kg`, `J`, `m s-1`, `kg m-3`, `rad s-1`; dimensionless data
has none):

    /                       attrs: request (JSON), summary (JSON), description
    /h5md                   attrs: version = [1, 1]
    /h5md/creator           attrs: name = "runout", version
    /h5md/author            attrs: name = "runout service"
    /h5md/modules/units     attrs: version = [1, 0], system = "SI"
    /observables/<name>/{step, time, value}  run-out, front, furthest, energies (T,);
                                         all `time` (and `step`) datasets are hard links to
                                         one. `step` counts integration steps from the
                                         start of the fill (generation and settling),
                                         `time` seconds from the release of the gate; both
                                         say so in their `counted_from` attribute
    /observables/peaks      the peak table (when the request asked for peaks): a compound
                            dataset (component, value_m_s, time_s, y_m, z_m), one row per
                            velocity component; `field_units` gives each field's unit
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

#: H5MD units module: version and unit system (https://nongnu.org/h5md/modules/units.html).
UNITS_MODULE_VERSION = (1, 0)
UNIT_SYSTEM = "SI"
#: Unit strings in the units module's syntax (factors separated by spaces, signed powers).
VELOCITY_UNIT = "m s-1"
DENSITY_UNIT = "kg m-3"
ANGULAR_VELOCITY_UNIT = "rad s-1"

#: Observable name in the file -> (RunRecord attribute, units).
_TRACKED_OBSERVABLES = {
    "runout_m": ("runout_m", "m"),
    "front_m": ("front_m", "m"),
    "furthest_m": ("furthest_m", "m"),
}
#: Particle time series in the file -> (TrajectorySeries attribute, units).
PARTICLE_SERIES = {
    "position": ("position_m", "m"),
    "velocity": ("velocity_m_s", VELOCITY_UNIT),
    "angular_velocity": ("angular_velocity_rad_s", ANGULAR_VELOCITY_UNIT),
}
FIELD_GRIDS = {"density_kg_m3": DENSITY_UNIT, "vy_m_s": VELOCITY_UNIT, "vz_m_s": VELOCITY_UNIT}

#: The peak table's rows and fields (the seed paper's Table 2 shape), with field units.
PEAK_FIELDS = (("value_m_s", VELOCITY_UNIT), ("time_s", "s"), ("y_m", "m"), ("z_m", "m"))
STEP_ORIGIN = "start of the fill (particle generation, then settling), before the release"
TIME_ORIGIN = "release of the gate (t = 0 s); the settling before it is not stored"

#: `description` of every group and dataset, by absolute path, then by final name.
DESCRIPTIONS = {
    "/": "runout result: a granular column collapse simulated with DEM (H5MD 1.1 layout); "
         "attributes `request` and `summary` hold the request and result.json as JSON",
    "/h5md": "H5MD metadata: format version, creator and author",
    "/h5md/creator": "the program that wrote this file",
    "/h5md/author": "who ran the simulation",
    "/h5md/modules": "H5MD modules this file uses",
    "/h5md/modules/units": "H5MD units module: every dimensionful dataset has a `unit` "
                           "attribute in SI",
    "/observables": "scalar time series at the output interval and the peak table",
    "/observables/runout_m": "run-out L(t): distance from the back wall holding the "
                             "summary's mass fraction of the deposit",
    "/observables/front_m": "front(t): the furthest point of the connected mass",
    "/observables/furthest_m": "furthest(t): the furthest particle surface from the back wall",
    "/observables/kinetic_energy_j": "total kinetic energy (translation and rotation)",
    "/observables/potential_energy_j": "gravitational potential energy of the grains",
    "/observables/elastic_energy_j": "elastic energy stored in the contact springs",
    "/observables/peaks": "peak table: the largest v_y and the most negative v_z of the "
                          "coarse-grained velocity fields over the occupied cells, with where "
                          "(y, z) and when (time since the release) each occurs",
    "/particles": "H5MD particle groups",
    "/particles/all": "every grain of the column",
    "/particles/all/box": "the simulation box: the channel, open (no periodic boundaries)",
    "/particles/all/box/edges": "channel width (x), length (y) and height (z)",
    "/particles/all/position": "grain centre positions (x across, y along, z up the channel)",
    "/particles/all/velocity": "grain translational velocities",
    "/particles/all/angular_velocity": "grain angular velocities",
    "/particles/all/radius": "grain radii (constant over the run)",
    "/particles/all/mass": "grain masses (constant over the run)",
    "/fields": "coarse-grained, width-averaged fields on a (z, y) grid, at the output times",
    "/fields/time_s": "field output times, seconds since the release (dimension scale)",
    "/fields/z_m": "grid cell centres up the channel (dimension scale)",
    "/fields/y_m": "grid cell centres along the channel (dimension scale)",
    "/fields/density_kg_m3": "coarse-grained bulk density (time, z, y)",
    "/fields/vy_m_s": "coarse-grained velocity along the channel (time, z, y)",
    "/fields/vz_m_s": "coarse-grained vertical velocity (time, z, y)",
    "/profiles": "width-averaged free-surface height h(y, t) at the output times",
    "/profiles/time_s": "profile times, seconds since the release (dimension scale)",
    "/profiles/y_m": "bin centres along the channel (dimension scale)",
    "/profiles/height_m": "free-surface height per bin (time, y)",
    "value": "the element's values, one per stored time (first axis)",
    "time": f"time of each stored value in seconds, counted from the {TIME_ORIGIN}",
    "step": f"integration step of each stored value, counted from the {STEP_ORIGIN}",
}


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


def ascii_attribute(text: str) -> np.bytes_:
    """A scalar fixed-length ASCII string attribute value (what H5MD asks for)."""
    return np.bytes_(text.encode("ascii"))


def set_units(dataset: h5py.Dataset, units: str) -> h5py.Dataset:
    """H5MD's `unit` (fixed-length ASCII, units-module syntax) where there is a dimension."""
    if units != DIMENSIONLESS:
        dataset.attrs["unit"] = ascii_attribute(units)
    name = dataset.name.rsplit("/", 1)[-1]
    if name == "step":
        dataset.attrs["counted_from"] = STEP_ORIGIN
    elif name == "time":
        dataset.attrs["counted_from"] = TIME_ORIGIN
    return dataset


def description(path: str) -> str | None:
    """The `description` of the object at `path`: by path, then by its final name."""
    return DESCRIPTIONS.get(path) or DESCRIPTIONS.get(path.rsplit("/", 1)[-1])


def describe_all(root: h5py.File) -> None:
    """Set `description` on every group and dataset reachable from the root (hard-linked
    objects once, under the first path that reaches them)."""
    seen: set = set()

    def visit(group: h5py.Group) -> None:
        for item in group.values():
            if item.id in seen:
                continue
            seen.add(item.id)
            text = description(item.name)
            if text is not None:
                item.attrs["description"] = text
            if isinstance(item, h5py.Group):
                visit(item)

    root.attrs["description"] = DESCRIPTIONS["/"]
    visit(root)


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
    units = h5md.create_group("modules/units")
    units.attrs["version"] = np.array(UNITS_MODULE_VERSION, dtype=np.int32)
    units.attrs["system"] = ascii_attribute(UNIT_SYSTEM)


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
    table = record.summary.get("peaks") if isinstance(record.summary, dict) else None
    if isinstance(table, dict):
        _write_peaks(observables, table)


def peak_rows(table: dict) -> list[tuple]:
    """(component, value_m_s, time_s, y_m, z_m) per component of a peak table; NaN where
    a peak is undefined (no occupied cell)."""

    def number(entry: dict, key: str) -> float:
        value = entry.get(key) if isinstance(entry, dict) else None
        return float(value) if isinstance(value, (int, float)) else float("nan")

    return [(component, *(number(entry, key) for key, _ in PEAK_FIELDS))
            for component, entry in table.items()
            if isinstance(entry, dict) and "value_m_s" in entry]  # not the table's parameters


def _write_peaks(observables: h5py.Group, table: dict) -> None:
    """The peak table as a compound dataset: one row per component."""
    rows = peak_rows(table)
    if not rows:
        return
    width = max(len(component) for component, *_ in rows)
    dtype = np.dtype([("component", f"S{width}"), *((key, "<f8") for key, _ in PEAK_FIELDS)])
    data = np.array([(c.encode("ascii"), *values) for c, *values in rows], dtype=dtype)
    peaks = observables.create_dataset("peaks", data=data)
    peaks.attrs["field_units"] = np.array(
        [b"", *(unit.encode("ascii") for _, unit in PEAK_FIELDS)], dtype="S8")
    peaks.attrs["time_counted_from"] = TIME_ORIGIN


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
    describe_all(root)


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
