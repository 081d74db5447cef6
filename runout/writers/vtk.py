"""ParaView sidecar: particle frames (.vtp + particles.pvd), the coarse-grained fields
(.vti + fields.pvd) and the channel's walls and gate (channel.vtp).

Format: VTK XML PolyData, `format="binary"` inline, zlib-compressed as VTK's own
`vtkZLibDataCompressor` writes it: each array is cut into 32 KiB blocks, each block
deflated; the UInt64 block header (number of blocks, block size, size of the last block,
compressed size of each block) is base64-encoded on its own, then the compressed blocks as
one base64 stream. The files stay valid XML, so they can be checked with any XML parser.
Each particle is a vertex cell, so ParaView shows points directly; use the "Point
Gaussian" representation scaled by `radius` for spheres. The `id` point array is the
particle's index, the same in every frame (ParaView's "Particle Pathlines" and
"Temporal Particles To Pathlines" filters follow it).

Fields: one VTK XML ImageData a field frame (`fields_NNNNNN.vti`, same encoding), the
(y, z) node grid as a 2-D image in the plane x = width_m / 2 (the channel's mid-width:
the fields are width averages, so the slice cuts through the particles), extent
0..0 x 0..Ny-1 x 0..Nz-1, origin and spacing in metres; point data `density_kg_m3`,
`vy_m_s`, `vz_m_s` (NaN where the node is empty), field data `TimeValue` (s since the
release) and `peak_min_density_kg_m3` (the peak table's density mask: a node counts
where density_kg_m3 > it; ParaView's Threshold filter shows the masked region).
`fields.pvd` lists the frames with their times. Frames are read one at a time, so a
streamed series (h5py datasets) never sits in memory whole.

Channel: `channel.vtp`, one quad cell a wall (floor, side_left, side_right, back, end as
engine.walls.channel_walls names them), each quad's normal pointing into the channel,
and the gate as a cell of its own. Cell data: `wall` (the name), `wall_id` (its index,
to colour by), `gate` (1 for the gate) and `removed_at_s` (0.0 for the gate, removed at
the release; NaN for walls that stay). Every time in the .pvd files counts from the
release, so the gate is already gone in every frame shown: the file is static (in no
.pvd), the gate is drawn closed where it stood, and a Threshold on `gate` = 0 hides it.
A scene without a reservoir has no gate cell.

Why by hand: the `vtk` wheel's XML writers write the same format, but it is a 566 MB
install, and at the same compression (zlib level 1) every hand-written file is smaller
and written in less CPU time: a 10,000-particle frame 1.084 MB in 21 ms against 1.086 MB
in 25 ms, an 861 x 141 field frame 304 kB in 7.0 ms against 9.6 ms, the channel 1.7 kB
against 3.3 kB (best of 30 on this 2-core machine; benchmarks/bench_vtk_writers.py,
docs/architecture.md).
Tests load every file with VTK's own reader where the wheel is installed.
"""

from __future__ import annotations

import base64
import os
import shutil
import zlib
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from engine.walls import channel_walls
from runout.record import FieldSeries, RunRecord, TrajectorySeries
from runout.writers.atomic import atomic_write_bytes

PARAVIEW_DIR = "paraview"
FRAME_PATTERN = "particles_{index:06d}.vtp"
INDEX_NAME = "particles.pvd"
FIELD_PATTERN = "fields_{index:06d}.vti"
FIELDS_INDEX_NAME = "fields.pvd"
#: Where the frames written during the run wait (runout.writers.vtk_ahead; hidden, never an
#: artifact, removed by write_paraview)
STAGE_DIR = ".paraview-ahead"
CHANNEL_NAME = "channel.vtp"
FIELD_NAMES = ("density_kg_m3", "vy_m_s", "vz_m_s")

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<i8"): "Int64", np.dtype("u1"): "UInt8"}
COMPRESSOR = "vtkZLibDataCompressor"
#: Uncompressed bytes per compressed block (VTK's default).
BLOCK_BYTES = 32768
#: zlib level: 6 (zlib's default) is 0.3% smaller than 1 and 2x slower on particle frames.
ZLIB_LEVEL = 1


def encode_binary(array: np.ndarray) -> str:
    """Base64 of (UInt64 byte count + little-endian data), VTK's uncompressed inline form."""
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()
    header = np.array([len(data)], dtype="<u8").tobytes()
    return base64.b64encode(header + data).decode("ascii")


def encode_compressed(array: np.ndarray) -> str:
    """VTK's zlib-compressed inline form: base64(UInt64 block header) + base64(blocks)."""
    # flat (an empty (0, 3) array casts too); the blocks are views of the array: no copy before zlib's
    data = memoryview(np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).reshape(-1)).cast("B")
    blocks = [data[i:i + BLOCK_BYTES] for i in range(0, len(data), BLOCK_BYTES)]
    compressed = [zlib.compress(block, ZLIB_LEVEL) for block in blocks]
    last = len(blocks[-1]) if blocks else 0
    header = np.array([len(blocks), BLOCK_BYTES, last, *map(len, compressed)], dtype="<u8")
    return (base64.b64encode(header.tobytes()) + base64.b64encode(b"".join(compressed))).decode("ascii")


def _data_array(name: str, array: np.ndarray, components: int = 1, tuples: bool = False) -> str:
    vtk_type = _VTK_TYPES[array.dtype.newbyteorder("<")]
    count = f' NumberOfTuples="{len(array) // components}"' if tuples else ""
    return (
        f'<DataArray type="{vtk_type}" Name={quoteattr(name)} NumberOfComponents="{components}"'
        f'{count} format="binary">{encode_compressed(array)}</DataArray>'
    )


def _string_array(name: str, values: list[str]) -> str:
    """A vtkStringArray: the strings NUL-terminated, as VTK's XML writer stores them."""
    data = np.frombuffer(b"".join(v.encode("ascii") + b"\0" for v in values), dtype="u1")
    return (f'<DataArray type="String" Name={quoteattr(name)} NumberOfTuples="{len(values)}"'
            f' format="binary">{encode_compressed(data)}</DataArray>')


def _field_data(values: dict[str, float]) -> str:
    """Whole-dataset scalars (`TimeValue` is the name ParaView reads a time from)."""
    arrays = [_data_array(k, np.array([v], dtype="<f8"), tuples=True) for k, v in values.items()]
    return "<FieldData>" + "".join(arrays) + "</FieldData>"


def _vtk_file(dataset: str, attributes: str, body: list[str]) -> bytes:
    """A VTK XML file of type `dataset` (PolyData, ImageData), zlib-compressed, UInt64 headers."""
    lines = [
        '<?xml version="1.0"?>',
        f'<VTKFile type="{dataset}" version="1.0" byte_order="LittleEndian"'
        f' header_type="UInt64" compressor="{COMPRESSOR}">',
        f"<{dataset}{attributes}>",
        *body,
        f"</{dataset}>",
        "</VTKFile>",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def _f8(array) -> np.ndarray:
    return np.asarray(array, dtype="<f8")


def frame_vtp(
    position_m: np.ndarray,
    velocity_m_s: np.ndarray,
    angular_velocity_rad_s: np.ndarray,
    radius_m: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
) -> bytes:
    """The PolyData XML of one frame: points, vertex cells and per-particle data; `extra`:
    more point arrays, one value a particle (a scene kind's `parked`)."""
    n = len(radius_m)
    ids = np.arange(n, dtype="<i8")
    return _vtk_file("PolyData", "", [
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0"'
        ' NumberOfStrips="0" NumberOfPolys="0">',
        '<PointData Scalars="radius" Vectors="velocity" GlobalIds="id">',
        _data_array("id", ids),
        _data_array("radius", _f8(radius_m)),
        _data_array("velocity", _f8(velocity_m_s), 3),
        _data_array("angular_velocity", _f8(angular_velocity_rad_s), 3),
        *(_data_array(name, np.asarray(values)) for name, values in (extra or {}).items()),
        "</PointData>",
        "<Points>",
        _data_array("position", _f8(position_m), 3),
        "</Points>",
        "<Verts>",
        _data_array("connectivity", ids),
        _data_array("offsets", ids + 1),
        "</Verts>",
        "</Piece>",
    ])


def collection_pvd(times_s: np.ndarray, file_names: list[str],
                   blocks: list[tuple[int, str]] | None = None) -> bytes:
    """The .pvd collection listing each frame file with its time (s since release).

    `blocks`: for each entry its (part, name), where one collection holds several series
    (a scene kind's particles and walls): ParaView reads the entries of one timestep as one
    multiblock dataset, a block a part, named by `name`; every timestep must then list
    every part (a missing one would change the output's type between steps)."""
    parts = blocks if blocks is not None else [None] * len(file_names)
    entries = [
        f'<DataSet timestep="{float(t)!r}" group="" part="{block[0] if block else 0}"'
        + (f" name={quoteattr(block[1])}" if block else "") + f" file={quoteattr(name)}/>"
        for t, name, block in zip(times_s, file_names, parts, strict=True)
    ]
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "<Collection>",
        *entries,
        "</Collection>",
        "</VTKFile>",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def write_vtk(trajectories: TrajectorySeries, out_dir: str | os.PathLike, *, ahead=None) -> list[str]:
    """Write out_dir/paraview/*.vtp and the .pvd index (last); return paths relative to
    out_dir. `ahead`: as write_fields'."""
    trajectories.validate()
    out = Path(out_dir)
    names = (ahead.adopt(out, "particles", trajectories.time_s, (trajectories.radius_m,))
             if ahead is not None else None)
    if names is None:
        names = [FRAME_PATTERN.format(index=i) for i in range(len(trajectories.time_s))]
        for i, name in enumerate(names):
            atomic_write_bytes(
                out / PARAVIEW_DIR / name,
                frame_vtp(
                    trajectories.position_m[i],
                    trajectories.velocity_m_s[i],
                    trajectories.angular_velocity_rad_s[i],
                    trajectories.radius_m,
                ),
            )
    atomic_write_bytes(out / PARAVIEW_DIR / INDEX_NAME, collection_pvd(trajectories.time_s, names))
    return [f"{PARAVIEW_DIR}/{name}" for name in [*names, INDEX_NAME]]


def _uniform_spacing(name: str, nodes: np.ndarray) -> float:
    """The step of evenly spaced nodes (1.0 for a single node); ValueError when uneven."""
    nodes = _f8(nodes)
    if len(nodes) < 2:
        return 1.0
    step = float(nodes[-1] - nodes[0]) / (len(nodes) - 1)
    if not (step > 0.0 and np.allclose(np.diff(nodes), step, rtol=1e-6, atol=0.0)):
        raise ValueError(f"fields.{name} is not evenly spaced: ImageData needs a uniform grid")
    return step


def field_vti(y_m: np.ndarray, z_m: np.ndarray, x_m: float, frame: dict[str, np.ndarray],
              field_data: dict[str, float]) -> bytes:
    """The ImageData XML of one field frame: (Nz, Ny) grids as point data of the image
    x = x_m, y = y_m, z = z_m (y varies fastest, as a C-ordered (Nz, Ny) array does)."""
    ny, nz = len(y_m), len(z_m)
    dy, dz = _uniform_spacing("y_m", y_m), _uniform_spacing("z_m", z_m)
    extent = f"0 0 0 {ny - 1} 0 {nz - 1}"
    attributes = (f' WholeExtent="{extent}" Origin="{float(x_m)!r} {float(y_m[0])!r} {float(z_m[0])!r}"'
                  f' Spacing="{dy!r} {dy!r} {dz!r}" Direction="1 0 0 0 1 0 0 0 1"')
    arrays = []
    for name, grid in frame.items():
        if np.shape(grid) != (nz, ny):
            raise ValueError(f"fields.{name} frame has shape {np.shape(grid)}, expected {(nz, ny)}")
        arrays.append(_data_array(name, _f8(grid).ravel()))
    return _vtk_file("ImageData", attributes, [
        _field_data(field_data),
        f'<Piece Extent="{extent}">',
        f'<PointData Scalars="{FIELD_NAMES[0]}">',
        *arrays,
        "</PointData>",
        "<CellData>",
        "</CellData>",
        "</Piece>",
    ])


def field_frame_vti(y_m: np.ndarray, z_m: np.ndarray, x_m: float, time_s: float,
                    peak_min_density_kg_m3: float | None, frame: dict[str, np.ndarray]) -> bytes:
    """The .vti of one field frame of a series: field_vti with its time and density mask."""
    field_data = {"TimeValue": float(time_s)}
    if peak_min_density_kg_m3 is not None:
        field_data["peak_min_density_kg_m3"] = float(peak_min_density_kg_m3)
    return field_vti(y_m, z_m, x_m, {key: np.asarray(frame[key]) for key in FIELD_NAMES}, field_data)


def write_fields(fields: FieldSeries, out_dir: str | os.PathLike, *, x_m: float = 0.0,
                 peak_min_density_kg_m3: float | None = None, ahead=None) -> list[str]:
    """Write out_dir/paraview/fields_*.vti and fields.pvd (last), reading one frame at a
    time; return the paths relative to out_dir. `ahead` (runout.writers.vtk_ahead.
    ParaViewAhead): frames written during the run, moved into place where they are these."""
    fields.validate()
    out = Path(out_dir)
    y_m, z_m = _f8(fields.y_m), _f8(fields.z_m)
    times = _f8(fields.times_s)
    names = (ahead.adopt(out, "fields", times, (y_m, z_m, x_m, peak_min_density_kg_m3))
             if ahead is not None else None)
    if names is None:
        names = [FIELD_PATTERN.format(index=i) for i in range(len(times))]
        for i, name in enumerate(names):
            frame = {key: getattr(fields, key)[i] for key in FIELD_NAMES}
            atomic_write_bytes(out / PARAVIEW_DIR / name,
                               field_frame_vti(y_m, z_m, x_m, times[i], peak_min_density_kg_m3, frame))
    atomic_write_bytes(out / PARAVIEW_DIR / FIELDS_INDEX_NAME, collection_pvd(times, names))
    return [f"{PARAVIEW_DIR}/{name}" for name in [*names, FIELDS_INDEX_NAME]]


def channel_quads(length_m: float, width_m: float, height_m: float,
                  reservoir_length_m: float | None) -> tuple[list, np.ndarray]:
    """The walls of engine.walls.channel_walls (the gate last, when there is one) and their
    quads' corners, (4 x walls, 3), four a wall: each spans the channel's other two extents,
    its vertices ordered so that its normal points to the particles' side."""
    walls = channel_walls(length_m, width_m, reservoir_length_m)
    extent = (float(width_m), float(length_m), float(height_m))
    points = []
    for wall in walls:
        b, c = (wall.axis + 1) % 3, (wall.axis + 2) % 3  # e_b x e_c = e_axis
        corners = [(0, 0), (1, 0), (1, 1), (0, 1)]
        if wall.sign < 0:
            corners.reverse()
        for u, v in corners:
            point = [0.0, 0.0, 0.0]
            point[wall.axis], point[b], point[c] = wall.position_m, u * extent[b], v * extent[c]
            points.append(point)
    return walls, np.array(points, dtype="<f8")


def polygons_vtp(points: np.ndarray, corners: int, cell_data: list[str]) -> bytes:
    """The PolyData XML of polygons of `corners` points each, their points in order
    (polygon k is points corners k .. corners (k + 1) - 1), with the cell data arrays given
    (`_data_array` / `_string_array` XML, one value a polygon; `wall_id` the scalars)."""
    n = len(points) // corners
    return _vtk_file("PolyData", "", [
        f'<Piece NumberOfPoints="{corners * n}" NumberOfVerts="0" NumberOfLines="0"'
        f' NumberOfStrips="0" NumberOfPolys="{n}">',
        '<CellData Scalars="wall_id">',
        *cell_data,
        "</CellData>",
        "<Points>",
        _data_array("position", _f8(points).reshape(-1, 3), 3),
        "</Points>",
        "<Polys>",
        _data_array("connectivity", np.arange(corners * n, dtype="<i8")),
        _data_array("offsets", corners * np.arange(1, n + 1, dtype="<i8")),
        "</Polys>",
        "</Piece>",
    ])


def channel_vtp(length_m: float, width_m: float, height_m: float,
                reservoir_length_m: float | None) -> bytes:
    """The PolyData XML of the channel: a quad a wall (`channel_quads`) with cell data."""
    walls, points = channel_quads(length_m, width_m, height_m, reservoir_length_m)
    n = len(walls)
    is_gate = np.array([w.name == "gate" for w in walls], dtype="u1")
    removed = np.where(is_gate == 1, 0.0, np.nan).astype("<f8")
    return polygons_vtp(points, 4, [
        _string_array("wall", [w.name for w in walls]),
        _data_array("wall_id", np.arange(n, dtype="<i8")),
        _data_array("gate", is_gate),
        _data_array("removed_at_s", removed),
    ])


def mesh_walls_vtp(walls: list[tuple[int, str, np.ndarray]]) -> bytes:
    """The PolyData XML of mesh walls where they stand at one instant (a scene kind's
    frame): `walls` is (wall_id, name, corners (3T, 3)) a wall, each triangle a cell with
    its wall's name (`wall`) and id (`wall_id`, the same in every frame, to colour by). No
    wall (all removed) is an empty PolyData: every frame of the series has its file."""
    corners = [np.asarray(c, dtype="<f8").reshape(-1, 3) for _, _, c in walls]
    counts = [len(c) // 3 for c in corners]
    names = [name for (_, name, _), count in zip(walls, counts) for _ in range(count)]
    ids = np.repeat(np.array([k for k, _, _ in walls], dtype="<i8"), counts)
    points = np.concatenate(corners) if corners else np.zeros((0, 3), dtype="<f8")
    return polygons_vtp(points, 3, [_string_array("wall", names), _data_array("wall_id", ids)])


def write_channel(channel: dict, out_dir: str | os.PathLike) -> str:
    """Write out_dir/paraview/channel.vtp from a request's `scene.channel`; return its path."""
    reservoir = channel.get("reservoir_length_m")
    atomic_write_bytes(Path(out_dir) / PARAVIEW_DIR / CHANNEL_NAME, channel_vtp(
        channel["length_m"], channel["width_m"], channel["height_m"],
        None if reservoir is None else float(reservoir)))
    return f"{PARAVIEW_DIR}/{CHANNEL_NAME}"


def _peak_min_density_kg_m3(record: RunRecord) -> float | None:
    """The peak table's density mask: the summary's, else the request material's default."""
    peaks_block = record.summary.get("peaks") if isinstance(record.summary, dict) else None
    if isinstance(peaks_block, dict) and peaks_block.get("min_density_kg_m3") is not None:
        return float(peaks_block["min_density_kg_m3"])
    material = (record.request.get("scene") or {}).get("material") or {}
    if material.get("density_kg_m3") is None:
        return None
    from engine.observables.peaks import bulk_density_threshold_kg_m3

    return bulk_density_threshold_kg_m3(float(material["density_kg_m3"]))


def write_paraview(record: RunRecord, out_dir: str | os.PathLike) -> dict[str, str]:
    """Every ParaView file the record allows; {artifact: path relative to out_dir}:
    "paraview_pvd" (particles, with trajectories), "paraview_fields_pvd" (with fields),
    "paraview_channel" (with either, when the request names the channel)."""
    artifacts = {}
    ahead = record.paraview_ahead
    if record.trajectories is not None:
        artifacts["paraview_pvd"] = write_vtk(record.trajectories, out_dir, ahead=ahead)[-1]
    channel = record.channel
    if record.fields is not None:
        artifacts["paraview_fields_pvd"] = write_fields(
            record.fields, out_dir, x_m=fields_plane_x_m((channel or {}).get("width_m")),
            peak_min_density_kg_m3=_peak_min_density_kg_m3(record), ahead=ahead)[-1]
    if artifacts and channel and all(k in channel for k in ("length_m", "width_m", "height_m")):
        artifacts["paraview_channel"] = write_channel(channel, out_dir)
    remove_stage(out_dir)  # what was not adopted (and a crashed attempt's frames)
    return artifacts


def remove_stage(out_dir: str | os.PathLike) -> None:
    """Remove the frames staged during a run (what was not adopted, an earlier attempt's)."""
    shutil.rmtree(Path(out_dir) / STAGE_DIR, ignore_errors=True)


def fields_plane_x_m(width_m: float | None) -> float:
    """x of the plane the field frames are drawn in: the channel's mid-width (0 unknown)."""
    return 0.5 * float(width_m) if width_m is not None else 0.0
