"""ParaView sidecar for particle trajectories: one .vtp per frame and a .pvd index.

Format: VTK XML PolyData, `format="binary"` inline, zlib-compressed as VTK's own
`vtkZLibDataCompressor` writes it: each array is cut into 32 KiB blocks, each block
deflated; the UInt64 block header (number of blocks, block size, size of the last block,
compressed size of each block) is base64-encoded on its own, then the compressed blocks as
one base64 stream. The files stay valid XML, so they can be checked with any XML parser.
Each particle is a vertex cell, so ParaView shows points directly; use the "Point
Gaussian" representation scaled by `radius` for spheres. The `id` point array is the
particle's index, the same in every frame (ParaView's "Particle Pathlines" and
"Temporal Particles To Pathlines" filters follow it).

Why by hand: the `vtk` wheel's vtkXMLPolyDataWriter writes the same format, but it is a
566 MB install, and on a 10,000-particle frame the hand-written file is as small (1.08 MB
either way, zlib) and faster to write (37 ms against 52 ms, best of 15 on this 2-core
machine; docs/architecture.md).
Tests load every file with VTK's own reader where the wheel is installed.
"""

from __future__ import annotations

import base64
import os
import zlib
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from runout.record import TrajectorySeries
from runout.writers.atomic import atomic_write_bytes

PARAVIEW_DIR = "paraview"
FRAME_PATTERN = "particles_{index:06d}.vtp"
INDEX_NAME = "particles.pvd"

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<i8"): "Int64"}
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
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()
    blocks = [data[i:i + BLOCK_BYTES] for i in range(0, len(data), BLOCK_BYTES)]
    compressed = [zlib.compress(block, ZLIB_LEVEL) for block in blocks]
    last = len(blocks[-1]) if blocks else 0
    header = np.array([len(blocks), BLOCK_BYTES, last, *map(len, compressed)], dtype="<u8")
    return (base64.b64encode(header.tobytes()) + base64.b64encode(b"".join(compressed))).decode("ascii")


def _data_array(name: str, array: np.ndarray, components: int = 1) -> str:
    vtk_type = _VTK_TYPES[array.dtype.newbyteorder("<")]
    return (
        f'<DataArray type="{vtk_type}" Name={quoteattr(name)} NumberOfComponents="{components}"'
        f' format="binary">{encode_compressed(array)}</DataArray>'
    )


def _f8(array) -> np.ndarray:
    return np.asarray(array, dtype="<f8")


def frame_vtp(
    position_m: np.ndarray,
    velocity_m_s: np.ndarray,
    angular_velocity_rad_s: np.ndarray,
    radius_m: np.ndarray,
) -> bytes:
    """The PolyData XML of one frame: points, vertex cells and per-particle data."""
    n = len(radius_m)
    ids = np.arange(n, dtype="<i8")
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian"'
        f' header_type="UInt64" compressor="{COMPRESSOR}">',
        "<PolyData>",
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0"'
        ' NumberOfStrips="0" NumberOfPolys="0">',
        '<PointData Scalars="radius" Vectors="velocity" GlobalIds="id">',
        _data_array("id", ids),
        _data_array("radius", _f8(radius_m)),
        _data_array("velocity", _f8(velocity_m_s), 3),
        _data_array("angular_velocity", _f8(angular_velocity_rad_s), 3),
        "</PointData>",
        "<Points>",
        _data_array("position", _f8(position_m), 3),
        "</Points>",
        "<Verts>",
        _data_array("connectivity", ids),
        _data_array("offsets", ids + 1),
        "</Verts>",
        "</Piece>",
        "</PolyData>",
        "</VTKFile>",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def collection_pvd(times_s: np.ndarray, file_names: list[str]) -> bytes:
    """The .pvd collection listing each frame file with its time (s since release)."""
    entries = [
        f'<DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(name)}/>'
        for t, name in zip(times_s, file_names, strict=True)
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


def write_vtk(trajectories: TrajectorySeries, out_dir: str | os.PathLike) -> list[str]:
    """Write out_dir/paraview/*.vtp and the .pvd index (last); return paths relative to out_dir."""
    trajectories.validate()
    out = Path(out_dir)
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
