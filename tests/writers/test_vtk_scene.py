"""ParaView fields (.vti + fields.pvd) and channel (channel.vtp): VTK's readers load them,
and what they read equals the record's arrays and the request's channel."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from runout.writers.vtk import write_paraview

vtk_xml = pytest.importorskip("vtkmodules.vtkIOXML")
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402


def _read(reader_class, path):
    reader = reader_class()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    return reader.GetOutput()


def _pvd(path) -> list[tuple[float, str]]:
    """The (timestep, file) entries of a .pvd (the vtk wheel has no vtkPVDReader: that is
    ParaView's own, so the collection is parsed as the XML it is)."""
    root = ET.parse(path).getroot()
    assert (root.get("type"), root.find("Collection") is not None) == ("Collection", True)
    return [(float(d.get("timestep")), d.get("file")) for d in root.findall("Collection/DataSet")]


def _field_data(dataset) -> dict[str, float]:
    data = dataset.GetFieldData()
    return {data.GetArrayName(i): float(vtk_to_numpy(data.GetArray(i))[0])
            for i in range(data.GetNumberOfArrays())}


def test_fields_series_equals_the_record(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    fields, channel = record.fields, record.channel
    artifacts = write_paraview(record, tmp_path)
    assert artifacts == {"paraview_fields_pvd": "paraview/fields.pvd",
                         "paraview_channel": "paraview/channel.vtp"}
    entries = _pvd(tmp_path / artifacts["paraview_fields_pvd"])
    assert [t for t, _ in entries] == fields.times_s.tolist()
    assert len({name for _, name in entries}) == len(entries)
    ny, nz = len(fields.y_m), len(fields.z_m)
    for frame, (time_s, name) in enumerate(entries):
        image = _read(vtk_xml.vtkXMLImageDataReader, tmp_path / "paraview" / name)
        assert image.GetDimensions() == (1, ny, nz)
        assert image.GetOrigin() == pytest.approx(
            (channel["width_m"] / 2, fields.y_m[0], fields.z_m[0]), abs=1e-15)
        spacing = image.GetSpacing()
        assert spacing[1:] == pytest.approx((fields.y_m[1] - fields.y_m[0],
                                             fields.z_m[1] - fields.z_m[0]), rel=1e-9)
        # the node (iz, iy) of the record is the image's point at (x_mid, y_m[iy], z_m[iz])
        iz, iy = nz // 3, ny // 4
        point = image.FindPoint(channel["width_m"] / 2, fields.y_m[iy], fields.z_m[iz])
        for key in ("density_kg_m3", "vy_m_s", "vz_m_s"):
            values = vtk_to_numpy(image.GetPointData().GetArray(key))
            np.testing.assert_array_equal(values.reshape(nz, ny), getattr(fields, key)[frame])
            assert values[point] == getattr(fields, key)[frame][iz, iy]
        assert _field_data(image) == {"TimeValue": time_s, "peak_min_density_kg_m3": 120.0}


def test_peak_mask_threshold_is_the_summarys(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    record.summary["peaks"]["min_density_kg_m3"] = 77.5
    write_paraview(record, tmp_path)
    image = _read(vtk_xml.vtkXMLImageDataReader, tmp_path / "paraview" / "fields_000000.vti")
    assert _field_data(image)["peak_min_density_kg_m3"] == 77.5


class _FrameAtATime:
    """A streamed dataset stand-in: shape, and indexing by one frame only."""

    def __init__(self, array, reads):
        self.shape, self._array, self._reads = array.shape, array, reads

    def __getitem__(self, index):
        assert isinstance(index, int), f"read {index!r}: more than one frame at a time"
        self._reads.append(index)
        return self._array[index]

    def __array__(self, *args, **kwargs):
        raise AssertionError("the whole series was read into memory")


def test_streamed_fields_are_read_a_frame_at_a_time(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    expected = record.fields.vy_m_s.copy()
    reads = []
    for key in ("density_kg_m3", "vy_m_s", "vz_m_s"):
        setattr(record.fields, key, _FrameAtATime(getattr(record.fields, key), reads))
    write_paraview(record, tmp_path)
    n = len(record.fields.times_s)
    assert sorted(reads) == sorted(list(range(n)) * 3)
    last = _read(vtk_xml.vtkXMLImageDataReader, tmp_path / "paraview" / f"fields_{n - 1:06d}.vti")
    np.testing.assert_array_equal(
        vtk_to_numpy(last.GetPointData().GetArray("vy_m_s")).reshape(expected.shape[1:]), expected[-1])


def test_channel_walls_and_gate(make_record, tmp_path):
    record = make_record(profiles=False, fields=False)
    channel = record.channel
    width, length, height = channel["width_m"], channel["length_m"], channel["height_m"]
    gate = channel["reservoir_length_m"]
    assert write_paraview(record, tmp_path)["paraview_channel"] == "paraview/channel.vtp"
    polydata = _read(vtk_xml.vtkXMLPolyDataReader, tmp_path / "paraview" / "channel.vtp")
    cells = polydata.GetCellData()
    names = cells.GetAbstractArray("wall")
    walls = [names.GetValue(i) for i in range(names.GetNumberOfValues())]
    assert walls == ["floor", "side_left", "side_right", "back", "end", "gate"]
    assert polydata.GetNumberOfPolys() == 6
    np.testing.assert_array_equal(vtk_to_numpy(cells.GetArray("wall_id")), np.arange(6))
    np.testing.assert_array_equal(vtk_to_numpy(cells.GetArray("gate")), [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(vtk_to_numpy(cells.GetArray("removed_at_s")),
                                  [np.nan] * 5 + [0.0])
    points = vtk_to_numpy(polydata.GetPoints().GetData())
    expected_box = {  # wall: (x range, y range, z range) of its quad
        "floor": ((0, width), (0, length), (0, 0)),
        "side_left": ((0, 0), (0, length), (0, height)),
        "side_right": ((width, width), (0, length), (0, height)),
        "back": ((0, width), (0, 0), (0, height)),
        "end": ((0, width), (length, length), (0, height)),
        "gate": ((0, width), (gate, gate), (0, height)),
    }
    inward = {"floor": (0, 0, 1), "side_left": (1, 0, 0), "side_right": (-1, 0, 0),
              "back": (0, 1, 0), "end": (0, -1, 0), "gate": (0, -1, 0)}
    for i, wall in enumerate(walls):
        ids = polydata.GetCell(i).GetPointIds()
        quad = points[[ids.GetId(k) for k in range(ids.GetNumberOfIds())]]
        assert quad.shape == (4, 3)
        box = np.stack([quad.min(axis=0), quad.max(axis=0)], axis=1)
        np.testing.assert_allclose(box, expected_box[wall], atol=1e-15)
        normal = np.cross(quad[1] - quad[0], quad[2] - quad[1])
        np.testing.assert_allclose(normal / np.linalg.norm(normal), inward[wall], atol=1e-12)


def test_no_gate_without_a_reservoir(make_record, tmp_path):
    record = make_record(profiles=False, fields=False)
    del record.request["scene"]["channel"]["reservoir_length_m"]
    write_paraview(record, tmp_path)
    polydata = _read(vtk_xml.vtkXMLPolyDataReader, tmp_path / "paraview" / "channel.vtp")
    names = polydata.GetCellData().GetAbstractArray("wall")
    assert [names.GetValue(i) for i in range(names.GetNumberOfValues())] == [
        "floor", "side_left", "side_right", "back", "end"]
    assert not vtk_to_numpy(polydata.GetCellData().GetArray("gate")).any()


def test_absent_when_not_requested(make_record, tmp_path):
    record = make_record(profiles=False, fields=False)
    assert set(write_paraview(record, tmp_path)) == {"paraview_pvd", "paraview_channel"}
    assert not list((tmp_path / "paraview").glob("fields*"))
    # no ParaView output at all: no channel either
    assert write_paraview(make_record(profiles=False, fields=False, trajectories=False),
                          tmp_path / "none") == {}
    assert not (tmp_path / "none").exists()
    # a request without a channel: the frames, no channel.vtp
    record = make_record(profiles=False, trajectories=False)
    del record.request["scene"]["channel"]
    assert set(write_paraview(record, tmp_path / "bare")) == {"paraview_fields_pvd"}
    assert not (tmp_path / "bare" / "paraview" / "channel.vtp").exists()


def test_uneven_grid_is_refused(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    record.fields.y_m = record.fields.y_m ** 2
    with pytest.raises(ValueError, match="evenly spaced"):
        write_paraview(record, tmp_path)
