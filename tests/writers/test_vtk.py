"""ParaView sidecar: .vtp frames and the .pvd index parse back to the trajectory numbers."""

import base64
import xml.etree.ElementTree as ET

import numpy as np

from runout.writers.vtk import write_vtk


def _decode(element: ET.Element, dtype: str) -> np.ndarray:
    """Undo VTK inline binary: base64 of (UInt64 byte count, little-endian values)."""
    raw = base64.b64decode(element.text)
    (count,) = np.frombuffer(raw[:8], dtype="<u8")
    assert count == len(raw) - 8
    values = np.frombuffer(raw[8:], dtype=dtype)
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
        assert (root.get("type"), root.get("byte_order"), root.get("header_type")) == (
            "PolyData", "LittleEndian", "UInt64")
        piece = root.find("PolyData/Piece")
        assert piece.get("NumberOfPoints") == piece.get("NumberOfVerts") == str(n_particles)
        points = _arrays(piece.find("Points"))["position"]
        assert points.get("type") == "Float64" and points.get("format") == "binary"
        np.testing.assert_array_equal(_decode(points, "<f8"), trajectories.position_m[frame])
        data = _arrays(piece.find("PointData"))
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
