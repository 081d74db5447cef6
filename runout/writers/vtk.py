"""ParaView sidecar for particle trajectories: one .vtp per frame and a .pvd index.

Format: VTK XML PolyData, `format="binary"` inline (base64 of a UInt64 byte count
followed by the little-endian array bytes, encoded as one stream, as VTK itself writes
uncompressed inline data). It is ~3x smaller than ascii and stays valid XML, so the files
can be checked with any XML parser. Each particle is a vertex cell, so ParaView shows
points directly; use the "Point Gaussian" representation scaled by `radius` for spheres.
"""

from __future__ import annotations

import base64
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from runout.record import TrajectorySeries
from runout.writers.atomic import atomic_write_bytes

PARAVIEW_DIR = "paraview"
FRAME_PATTERN = "particles_{index:06d}.vtp"
INDEX_NAME = "particles.pvd"

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<i8"): "Int64"}


def encode_binary(array: np.ndarray) -> str:
    """Base64 of (UInt64 byte count + little-endian data), VTK's uncompressed inline form."""
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()
    header = np.array([len(data)], dtype="<u8").tobytes()
    return base64.b64encode(header + data).decode("ascii")


def _data_array(name: str, array: np.ndarray, components: int = 1) -> str:
    vtk_type = _VTK_TYPES[array.dtype.newbyteorder("<")]
    return (
        f'<DataArray type="{vtk_type}" Name={quoteattr(name)} NumberOfComponents="{components}"'
        f' format="binary">{encode_binary(array)}</DataArray>'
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
        ' header_type="UInt64">',
        "<PolyData>",
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0"'
        ' NumberOfStrips="0" NumberOfPolys="0">',
        '<PointData Scalars="radius" Vectors="velocity">',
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
