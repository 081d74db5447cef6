"""result.h5 reopened with plain h5py: every dataset and attribute matches the record."""

import json
import math
import os
from importlib import metadata

import h5py
import numpy as np
import pytest

from runout.writers.h5md import read_result_h5, write_result_h5


def _datasets(group: h5py.Group, prefix: str = "") -> dict[str, h5py.Dataset]:
    """Every dataset under `group` by path, hard links included (visititems skips them)."""
    found = {}
    for name, item in group.items():
        path = f"{prefix}{name}"
        if isinstance(item, h5py.Dataset):
            found[path] = item
        else:
            found.update(_datasets(item, f"{path}/"))
    return found


def _fixed_ascii(obj, name: str) -> str:
    """The attribute's text, asserting H5MD's type: scalar fixed-length ASCII string."""
    attribute = obj.attrs.get_id(name)
    kind = attribute.get_type()
    assert isinstance(kind, h5py.h5t.TypeStringID) and not kind.is_variable_str(), name
    assert kind.get_cset() == h5py.h5t.CSET_ASCII and attribute.shape == (), name
    return obj.attrs[name].decode("ascii")


def _expected(record) -> dict[str, tuple[np.ndarray, str]]:
    """The file's datasets as the layout promises them: path -> (values, units)."""
    expected = {}
    observables = {
        "runout_m": record.runout_m, "front_m": record.front_m, "furthest_m": record.furthest_m,
        "kinetic_energy_j": record.energies["kinetic_j"],
        "potential_energy_j": record.energies["potential_j"],
        "elastic_energy_j": record.energies["elastic_j"],
    }
    for name, values in observables.items():
        units = "J" if name.endswith("_j") else "m"
        expected[f"observables/{name}/value"] = (values, units)
        expected[f"observables/{name}/time"] = (record.times_s, "s")
    if record.trajectories is not None:
        tr = record.trajectories
        for name, values, units in (("position", tr.position_m, "m"),
                                    ("velocity", tr.velocity_m_s, "m s-1"),
                                    ("angular_velocity", tr.angular_velocity_rad_s, "rad s-1")):
            expected[f"particles/all/{name}/value"] = (values, units)
            expected[f"particles/all/{name}/time"] = (tr.time_s, "s")
            expected[f"particles/all/{name}/step"] = (tr.step, "1")
        expected["particles/all/radius"] = (tr.radius_m, "m")
        expected["particles/all/mass"] = (tr.mass_kg, "kg")
        expected["particles/all/box/edges"] = (np.array([0.15, 2.15, 0.35]), "m")
    if record.fields is not None:
        f = record.fields
        expected.update({
            "fields/y_m": (f.y_m, "m"), "fields/z_m": (f.z_m, "m"),
            "fields/time_s": (f.times_s, "s"),
            "fields/density_kg_m3": (f.density_kg_m3, "kg m-3"),
            "fields/vy_m_s": (f.vy_m_s, "m s-1"), "fields/vz_m_s": (f.vz_m_s, "m s-1"),
        })
    if record.profiles is not None:
        expected.update({
            "profiles/y_m": (record.profiles.y_m, "m"),
            "profiles/time_s": (record.times_s, "s"),
            "profiles/height_m": (record.profiles.height_m, "m"),
        })
    return expected


@pytest.fixture
def full(make_record, tmp_path):
    record = make_record()
    path = write_result_h5(tmp_path / "result.h5", record)
    return record, path


def test_every_dataset_equals_the_record(full):
    record, path = full
    expected = _expected(record)
    with h5py.File(path, "r") as root:
        found = _datasets(root)
        assert sorted(found) == sorted([*expected, "observables/peaks"])
        for name, (values, units) in expected.items():
            np.testing.assert_array_equal(found[name][()], values, err_msg=name)
            assert found[name].dtype == np.asarray(values).dtype, name
            assert "units" not in found[name].attrs, name  # H5MD's `unit` only
            if units == "1":
                assert "unit" not in found[name].attrs, name
            else:
                assert _fixed_ascii(found[name], "unit") == units, name


def test_h5md_metadata_and_root_attributes(full):
    record, path = full
    with h5py.File(path, "r") as root:
        assert set(root.attrs) == {"request", "summary", "description"}
        assert json.loads(root.attrs["request"]) == record.request
        assert json.loads(root.attrs["summary"]) == record.summary
        np.testing.assert_array_equal(root["h5md"].attrs["version"], [1, 1])
        creator = root["h5md/creator"].attrs
        assert (creator["name"], creator["version"]) == ("runout", metadata.version("runout"))
        assert root["h5md/author"].attrs["name"] == "runout service"
        box = root["particles/all/box"]
        assert box.attrs["dimension"] == 3
        assert list(box.attrs["boundary"]) == ["none", "none", "none"]


def test_shared_time_axes_are_hard_links(full):
    _, path = full
    with h5py.File(path, "r") as root:
        assert root["observables/front_m/time"] == root["observables/runout_m/time"]
        assert root["particles/all/velocity/step"] == root["particles/all/position/step"]


def test_fields_and_profiles_carry_dimension_scales(full):
    _, path = full
    with h5py.File(path, "r") as root:
        for name in ("density_kg_m3", "vy_m_s", "vz_m_s"):
            dims = root[f"fields/{name}"].dims
            assert [d[0].name for d in dims] == ["/fields/time_s", "/fields/z_m", "/fields/y_m"]
            assert [d.label for d in dims] == ["time_s", "z_m", "y_m"]
        dims = root["profiles/height_m"].dims
        assert [d[0].name for d in dims] == ["/profiles/time_s", "/profiles/y_m"]


def test_big_arrays_are_compressed_in_frame_chunks(full):
    record, path = full
    with h5py.File(path, "r") as root:
        density = root["fields/density_kg_m3"]
        assert density.compression == "gzip"
        assert density.chunks == (1, *record.fields.density_kg_m3.shape[1:])


def test_absent_outputs_have_no_groups(make_record, tmp_path):
    record = make_record(profiles=False, fields=False, trajectories=False)
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        assert set(root) == {"h5md", "observables"}
        assert sorted(_datasets(root)) == sorted(_expected(record))  # no peaks asked for


def test_request_json_round_trips_with_nan_as_null(make_record, tmp_path):
    record = make_record(fields=False, trajectories=False)
    record.request["run"]["tolerance"] = math.nan
    record.request["psd"] = {"radius_m": [0.005, 0.015], "fraction": [0.0, 1.0]}
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        request = json.loads(root.attrs["request"])
    assert request["run"]["tolerance"] is None
    assert request["psd"] == {"radius_m": [0.005, 0.015], "fraction": [0.0, 1.0]}
    assert list(request) == list(record.request)  # key order kept


def test_box_without_channel_in_request_has_no_edges(make_record, tmp_path):
    record = make_record(profiles=False, fields=False)
    del record.request["scene"]["channel"]
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        assert "edges" not in root["particles/all/box"]
        assert root["particles/all/box"].attrs["dimension"] == 3


def test_reader_rebuilds_the_record(full):
    record, path = full
    back = read_result_h5(path)
    assert back.request == record.request and back.summary == record.summary
    for name in ("times_s", "runout_m", "front_m", "furthest_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(record, name))
    assert back.energies.keys() == record.energies.keys()
    for key in record.energies:
        np.testing.assert_array_equal(back.energies[key], record.energies[key])
    for part in ("profiles", "fields", "trajectories"):
        mine, theirs = getattr(record, part), getattr(back, part)
        for field, values in vars(mine).items():
            np.testing.assert_array_equal(getattr(theirs, field), values, err_msg=field)


def test_reader_keeps_absent_parts_none(make_record, tmp_path):
    record = make_record(profiles=False, fields=False, trajectories=False)
    record.energies = {"kinetic_j": record.energies["kinetic_j"]}
    back = read_result_h5(write_result_h5(tmp_path / "r.h5", record))
    assert (back.profiles, back.fields, back.trajectories) == (None, None, None)
    assert list(back.energies) == ["kinetic_j"]


def test_invalid_record_writes_nothing(make_record, tmp_path):
    record = make_record(fields=False, trajectories=False)
    record.front_m = record.front_m[:-2]
    with pytest.raises(ValueError, match="front_m"):
        write_result_h5(tmp_path / "result.h5", record)
    assert os.listdir(tmp_path) == []


def _objects(group: h5py.Group) -> dict[str, h5py.HLObject]:
    """Every group and dataset under `group` by path, hard links included."""
    found = {}
    for name, item in group.items():
        found[f"{group.name.rstrip('/')}/{name}"] = item
        if isinstance(item, h5py.Group):
            found.update(_objects(item))
    return found


def test_units_module_is_declared(full):
    _, path = full
    with h5py.File(path, "r") as root:
        units = root["h5md/modules/units"]
        np.testing.assert_array_equal(units.attrs["version"], [1, 0])
        assert _fixed_ascii(units, "system") == "SI"


def test_every_group_and_dataset_has_a_description(full):
    _, path = full
    with h5py.File(path, "r") as root:
        assert root.attrs["description"]
        for name, item in _objects(root).items():
            text = item.attrs.get("description")
            assert isinstance(text, str) and len(text) > 10, name


def test_step_counts_from_the_fill_and_time_from_the_release(full):
    _, path = full
    with h5py.File(path, "r") as root:
        for element in ("particles/all/position", "observables/runout_m"):
            assert "release" in root[f"{element}/time"].attrs["counted_from"]
            assert "release" in root[f"{element}/time"].attrs["description"]
        assert "fill" in root["particles/all/position/step"].attrs["counted_from"]
        assert "fill" in root["particles/all/position/step"].attrs["description"]


def test_peak_table_is_a_dataset_equal_to_the_summary(full):
    record, path = full
    with h5py.File(path, "r") as root:
        peaks = root["observables/peaks"]
        rows = peaks[()]
        assert list(peaks.attrs["field_units"]) == [b"", b"m s-1", b"s", b"m", b"m"]
        assert "release" in peaks.attrs["time_counted_from"]
    assert [c.decode() for c in rows["component"]] == list(record.summary["peaks"])
    for row in rows:
        entry = record.summary["peaks"][row["component"].decode()]
        for key in ("value_m_s", "time_s", "y_m", "z_m"):
            assert row[key] == entry[key], key


def test_undefined_peaks_are_nan(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    record.summary["peaks"]["vz"] = {"value_m_s": None, "time_s": None, "y_m": None, "z_m": None}
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        vz = root["observables/peaks"][1]
    assert vz["component"] == b"vz" and all(math.isnan(vz[k]) for k in ("value_m_s", "y_m"))


def test_pyh5md_reads_the_file(make_record, tmp_path):
    """pyh5md (PyPI, the H5MD authors' Python module) opens the file as H5MD and reads its
    elements by their kinds: time-dependent series and fixed datasets. (It refuses a
    time series without `step`, which H5MD requires: runs always store steps.)"""
    pyh5md = pytest.importorskip("pyh5md")
    record = make_record()
    record.steps = np.arange(len(record.times_s), dtype=np.int64) * 350 + 9000
    path = write_result_h5(tmp_path / "result.h5", record)
    with pyh5md.File(str(path), "r") as f:
        particles = f.particles_group("all")
        position = pyh5md.element(particles, "position")
        assert position.element_type == "TimeElement"
        np.testing.assert_array_equal(position.value[()], record.trajectories.position_m)
        np.testing.assert_array_equal(position.step[()], record.trajectories.step)
        np.testing.assert_array_equal(position.time[()], record.trajectories.time_s)
        assert position.value.attrs["unit"] == b"m"
        velocity = pyh5md.element(particles, "velocity")
        assert velocity.value.attrs["unit"] == b"m s-1"
        assert pyh5md.element(particles, "radius").element_type == "FixedElement"
        edges = pyh5md.element(particles["box"], "edges")
        np.testing.assert_array_equal(edges.value[()], [0.15, 2.15, 0.35])
        runout = pyh5md.element(f["observables"], "runout_m")
        np.testing.assert_array_equal(runout.value[()], record.runout_m)
        np.testing.assert_array_equal(runout.step[()], record.steps)
        assert pyh5md.element(f["observables"], "peaks").element_type == "FixedElement"


def test_streamed_frames_get_the_same_units_and_descriptions(make_record, tmp_path):
    """h5frames' datasets (appended during the run) end up like the in-memory ones."""
    from runout.writers.h5frames import FrameStream

    record = make_record(profiles=False)
    stream = FrameStream(tmp_path / ".frames.h5")
    f, tr = record.fields, record.trajectories
    for i in range(len(f.times_s)):
        stream.append_fields(f.times_s[i], f.y_m, f.z_m, f.density_kg_m3[i], f.vy_m_s[i],
                             f.vz_m_s[i])
    for i in range(len(tr.time_s)):
        stream.append_particles(tr.step[i], tr.time_s[i], tr.position_m[i], tr.velocity_m_s[i],
                                tr.angular_velocity_rad_s[i])
    record.fields = stream.field_series(f.y_m, f.z_m)
    record.trajectories = stream.trajectory_series(tr.radius_m, tr.mass_kg)
    record.frames = stream
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        for name, item in _objects(root).items():
            assert item.attrs.get("description") and "units" not in item.attrs, name
        assert _fixed_ascii(root["particles/all/velocity/value"], "unit") == "m s-1"
        assert _fixed_ascii(root["particles/all/angular_velocity/value"], "unit") == "rad s-1"
        assert _fixed_ascii(root["fields/density_kg_m3"], "unit") == "kg m-3"
        assert "unit" not in root["particles/all/position/step"].attrs
        assert "fill" in root["particles/all/position/step"].attrs["counted_from"]


def test_peak_table_parameters_are_not_rows(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    record.summary["peaks"]["definition"] = {"mask_density_kg_m3": 120.0}
    record.summary["peaks"]["kernel"] = "gaussian"
    path = write_result_h5(tmp_path / "result.h5", record)
    with h5py.File(path, "r") as root:
        assert list(root["observables/peaks"]["component"]) == [b"vy", b"vz"]
