"""ParaView sidecar: .vtp frames and the .pvd index parse back to the trajectory numbers."""

import base64
import math
import xml.etree.ElementTree as ET
import zlib

import numpy as np
import pytest

from runout.writers.vtk import BLOCK_BYTES, write_vtk


def _decode(element: ET.Element, dtype: str) -> np.ndarray:
    """Undo VTK's zlib-compressed inline binary: base64 of the UInt64 block header
    (blocks, block size, last block size, compressed sizes), then base64 of the blocks."""
    text = element.text
    (n_blocks,) = np.frombuffer(base64.b64decode(text[:12])[:8], dtype="<u8")
    header_chars = 4 * math.ceil(8 * (3 + int(n_blocks)) / 3)
    header = np.frombuffer(base64.b64decode(text[:header_chars]), dtype="<u8")
    block_size, last, sizes = int(header[1]), int(header[2]), header[3:]
    assert block_size == BLOCK_BYTES and len(sizes) == n_blocks
    blob = base64.b64decode(text[header_chars:])
    assert len(blob) == int(sizes.sum())
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    raw = b"".join(zlib.decompress(blob[a:b]) for a, b in zip(offsets[:-1], offsets[1:]))
    assert len(raw) == block_size * (int(n_blocks) - 1) + last
    values = np.frombuffer(raw, dtype=dtype)
    components = int(element.get("NumberOfComponents", "1"))
    return values.reshape(-1, components) if components > 1 else values


def _arrays(parent: ET.Element) -> dict[str, ET.Element]:
    return {a.get("Name"): a for a in parent.findall("DataArray")}


def test_frames_and_index(make_record, tmp_path):
    trajectories = make_record(profiles=False, fields=False).trajectories
    written = write_vtk(trajectories, tmp_path)
    n_frames, n_particles = trajectories.position_m.shape[:2]
    assert written[-1] == "paraview/particles.pvd"
    assert len(written) == n_frames + 1

    index = ET.parse(tmp_path / "paraview" / "particles.pvd").getroot()
    assert index.get("type") == "Collection"
    datasets = index.findall("Collection/DataSet")
    assert [float(d.get("timestep")) for d in datasets] == [0.0, 0.5, 1.0]
    assert [f"paraview/{d.get('file')}" for d in datasets] == written[:-1]

    for frame, dataset in enumerate(datasets):
        root = ET.parse(tmp_path / "paraview" / dataset.get("file")).getroot()
        assert (root.get("type"), root.get("byte_order"), root.get("header_type"),
                root.get("compressor")) == (
            "PolyData", "LittleEndian", "UInt64", "vtkZLibDataCompressor")
        piece = root.find("PolyData/Piece")
        assert piece.get("NumberOfPoints") == piece.get("NumberOfVerts") == str(n_particles)
        points = _arrays(piece.find("Points"))["position"]
        assert points.get("type") == "Float64" and points.get("format") == "binary"
        np.testing.assert_array_equal(_decode(points, "<f8"), trajectories.position_m[frame])
        data = _arrays(piece.find("PointData"))
        assert piece.find("PointData").get("GlobalIds") == "id"
        np.testing.assert_array_equal(_decode(data["id"], "<i8"), np.arange(n_particles))
        np.testing.assert_array_equal(_decode(data["radius"], "<f8"), trajectories.radius_m)
        np.testing.assert_array_equal(_decode(data["velocity"], "<f8"),
                                      trajectories.velocity_m_s[frame])
        np.testing.assert_array_equal(_decode(data["angular_velocity"], "<f8"),
                                      trajectories.angular_velocity_rad_s[frame])
        verts = _arrays(piece.find("Verts"))
        np.testing.assert_array_equal(_decode(verts["connectivity"], "<i8"),
                                      np.arange(n_particles))
        np.testing.assert_array_equal(_decode(verts["offsets"], "<i8"),
                                      np.arange(1, n_particles + 1))


def test_only_vtk_files_in_the_sidecar_folder(make_record, tmp_path):
    trajectories = make_record(profiles=False, fields=False).trajectories
    written = write_vtk(trajectories, tmp_path)
    on_disk = sorted(f"paraview/{p.name}" for p in (tmp_path / "paraview").iterdir())
    assert on_disk == sorted(written)  # no temporary files left behind


def test_vtk_reads_every_file(make_record, tmp_path):
    """VTK's own XML reader (the `vtk` wheel) loads every frame the .pvd lists, with the
    particle ids, and the arrays equal the trajectories."""
    vtk = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    trajectories = make_record(profiles=False, fields=False).trajectories
    write_vtk(trajectories, tmp_path)
    datasets = ET.parse(tmp_path / "paraview" / "particles.pvd").getroot().findall(
        "Collection/DataSet")
    assert len(datasets) == len(trajectories.time_s)
    for frame, dataset in enumerate(datasets):
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(str(tmp_path / "paraview" / dataset.get("file")))
        reader.Update()
        assert reader.GetErrorCode() == 0
        polydata = reader.GetOutput()
        n = len(trajectories.radius_m)
        assert polydata.GetNumberOfPoints() == polydata.GetNumberOfVerts() == n
        np.testing.assert_array_equal(vtk_to_numpy(polydata.GetPoints().GetData()),
                                      trajectories.position_m[frame])
        point_data = polydata.GetPointData()
        np.testing.assert_array_equal(vtk_to_numpy(point_data.GetGlobalIds()), np.arange(n))
        np.testing.assert_array_equal(vtk_to_numpy(point_data.GetArray("velocity")),
                                      trajectories.velocity_m_s[frame])
        np.testing.assert_array_equal(vtk_to_numpy(point_data.GetArray("angular_velocity")),
                                      trajectories.angular_velocity_rad_s[frame])
        np.testing.assert_array_equal(vtk_to_numpy(point_data.GetArray("radius")),
                                      trajectories.radius_m)


def test_big_frames_span_several_compressed_blocks(tmp_path):
    """A frame bigger than one 32 KiB block is cut into blocks that VTK reads back."""
    vtk = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    from runout.writers.vtk import frame_vtp

    rng = np.random.default_rng(3)
    n = 5000  # 120 kB of positions: 4 blocks
    position = rng.uniform(0.0, 1.0, size=(n, 3))
    path = tmp_path / "big.vtp"
    path.write_bytes(frame_vtp(position, position * 2, position * 3, rng.uniform(size=n)))
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    np.testing.assert_array_equal(vtk_to_numpy(reader.GetOutput().GetPoints().GetData()), position)
    root = ET.parse(path).getroot()
    points = _arrays(root.find("PolyData/Piece/Points"))["position"]
    np.testing.assert_array_equal(_decode(points, "<f8"), position)
