"""A bench-test scene kind's files for a designer (issue 27 section 4): with "particles" its
frames in result.h5 (H5MD, like the column's trajectories, with the mesh walls' corners a
frame) and ParaView files that VTK's readers load, one scene.pvd opening the grains and
the walls as two blocks of one time series; always its plot; the service lists and serves
them like the column's. Small real runs (200 grains, about 2 s each)."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from api_schemas.request import SimulationRequest
from runout.pipeline import run_request
from runout.writers.kind_files import FRAMES_FILE, KindFrames
from runout.writers.kind_plots import flank_line, steady_line

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import LiveServer, tiny_kind_request  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
INTERVAL_S = {"lift": 0.02, "hopper": 0.05, "drum": 0.05}


def kind_body(case: str, particles: bool = True) -> dict:
    kind = {"lift": "cylinder_lift", "heap": "cylinder_lift", "hopper": "hopper_discharge",
            "drum": "rotating_drum"}[case]
    body = tiny_kind_request(kind)
    if case == "lift":  # lifted at 0.5 m/s: it moves, then it is removed once clear of the grains
        body["scene"]["cylinder"]["lift_speed_m_s"] = 0.5
    if particles:
        body["outputs"] = ["particles"]
        body["run"]["trajectory_interval_s"] = INTERVAL_S[case]
    return body


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """case -> (out_dir, summary): the lifted tube, the silo and the drum with "particles";
    "heap": the tube removed at once, without "particles"."""
    done = {}
    for case, particles in (("lift", True), ("hopper", True), ("drum", True), ("heap", False)):
        out = tmp_path_factory.mktemp(case)
        done[case] = out, run_request(SimulationRequest.model_validate(kind_body(case, particles)), out)
    return done


@pytest.mark.parametrize("case", ["lift", "hopper", "drum"])
def test_the_frames_are_in_result_h5_like_the_columns_trajectories(runs, case):
    out, summary = runs[case]
    assert not (out / FRAMES_FILE).exists()  # moved into place as result.h5
    with h5py.File(out / "result.h5", "r") as f:
        parts = f["particles/all"]
        n = summary["fill"]["particle_count"]
        times, steps = parts["position/time"][()], parts["position/step"][()]
        s = len(times)
        for name in ("position", "velocity", "angular_velocity"):
            assert parts[f"{name}/value"].shape == (s, n, 3)
            assert parts[f"{name}/time"].id == parts["position/time"].id  # H5MD: one time, hard-linked
        assert parts["parked/value"].shape == (s, n) and parts["parked/step"].id == parts["position/step"].id
        # t = 0, then every trajectory interval (the nearest sample), and the final state last
        assert times[0] == 0.0 and np.all(np.diff(times) > 0.0) and np.all(np.diff(steps) > 0)
        assert times[-1] == pytest.approx(summary["numerics"]["stopped_at_s"], abs=1e-12)
        assert np.allclose(np.diff(times[:-1]), INTERVAL_S[case], atol=0.5 * summary["request"]["run"]["output_interval_s"])
        assert parts["radius"].shape == parts["mass"].shape == (n,)
        parked = parts["parked/value"][()].astype(bool)
        assert not np.any(parked[:-1] & ~parked[1:])  # a parked grain stays parked
        assert parked[-1].sum() == summary["particles_lost"] + (summary["particles_discharged"] or 0)
        for name, wall in f["walls"].items():
            frames = wall["position/value"]
            triangles = wall["triangles"][()]
            assert frames.shape[1:] == (3 * len(triangles), 3) and triangles.max() == frames.shape[1] - 1
            assert set(wall["position/step"][()]) <= set(steps)
            if "vertices" in wall:  # standing at the end: its last frame is where it stands
                np.testing.assert_array_equal(wall["vertices"][()], frames[-1])
    if case == "hopper":
        assert parked[-1].sum() > 0 and not parked[0].any()


def test_moving_walls_move_between_frames_and_a_removed_tube_leaves_the_frames(runs):
    with h5py.File(runs["drum"][0] / "result.h5", "r") as f:
        shell = f["walls/shell/position/value"]
        assert shell.shape[0] == f["particles/all/position/time"].shape[0]
        first, second = shell[0], shell[1]
        assert np.abs(second - first).max() > 1e-3  # turned
        radius = 0.5 * runs["drum"][1]["drum"]["diameter_m"]
        for corners in (first, second):  # about the axis (0, y, R): distances from it are kept
            np.testing.assert_allclose(np.hypot(corners[:, 0], corners[:, 2] - radius),
                                       np.hypot(first[:, 0], first[:, 2] - radius), atol=1e-12)
    _, lifted = runs["lift"]
    with h5py.File(runs["lift"][0] / "result.h5", "r") as f:
        tube = f["walls/tube"]
        t = tube["position/time"][()]
        z = tube["position/value"][()][:, :, 2]
        # lifted at its speed, all of it at once, until it is removed (fewer frames, no end state)
        np.testing.assert_allclose(z[1:] - z[:1], (t[1:] - t[0])[:, None] * 0.5 * np.ones_like(z[1:]), atol=1e-9)
        assert 2 <= len(t) < f["particles/all/position/time"].shape[0] and "vertices" not in tube
    with h5py.File(runs["hopper"][0] / "result.h5", "r") as f:
        silo = f["walls/silo/position/value"][()]
        assert np.array_equal(silo[0], silo[-1])  # a silo stands still


def test_without_particles_a_kind_writes_its_final_state_only(runs):
    out, summary = runs["heap"]
    assert summary["request"].get("outputs", []) == []
    assert not (out / "paraview").exists() and not (out / FRAMES_FILE).exists()
    with h5py.File(out / "result.h5", "r") as f:
        parts = f["particles/all"]
        n = summary["fill"]["particle_count"]
        assert parts["position/value"].shape == parts["velocity/value"].shape == (1, n, 3)
        assert parts["parked/value"].shape == (1, n) and "angular_velocity" not in parts
        assert parts["position/time"][()].tolist() == [summary["numerics"]["stopped_at_s"]]
        assert all("position" not in wall for wall in f["walls"].values())
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["heap_profile.png"]


def _poly(path):
    """(points, {array: values}, cell count, the PolyData) of a .vtp, read by VTK's reader."""
    vtk_xml = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    reader = vtk_xml.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    data = reader.GetOutput()
    points = data.GetPoints()
    position = vtk_to_numpy(points.GetData()) if points is not None and data.GetNumberOfPoints() else np.zeros((0, 3))
    arrays = {}
    for attributes in (data.GetPointData(), data.GetCellData()):
        for i in range(attributes.GetNumberOfArrays()):
            if attributes.GetArray(i) is not None:  # not the string array `wall` (read below)
                arrays[attributes.GetArrayName(i)] = vtk_to_numpy(attributes.GetArray(i))
    cells = data.GetNumberOfCells()
    return position, arrays, cells, data


@pytest.mark.parametrize("case", ["lift", "drum", "hopper"])
def test_paraview_files_load_and_scene_pvd_opens_grains_and_walls_at_the_frames_times(runs, case):
    out, _ = runs[case]
    folder = out / "paraview"
    root = ET.parse(folder / "scene.pvd").getroot()
    assert root.get("type") == "Collection"
    entries = [(float(d.get("timestep")), d.get("part"), d.get("name"), d.get("file"))
               for d in root.findall("Collection/DataSet")]
    with h5py.File(out / "result.h5", "r") as f:
        parts = f["particles/all"]
        times = parts["position/time"][()]
        # every instant lists both blocks, the grains (part 0) and the walls (part 1), times increasing
        assert [(t, p, n) for t, p, n, _ in entries] == [
            (float(t), part, name) for t in times for part, name in (("0", "particles"), ("1", "walls"))]
        assert all((folder / file).is_file() for *_, file in entries)
        assert sorted(p.name for p in folder.iterdir()) == sorted(["scene.pvd", *(e[3] for e in entries)])
        walls = [(name, wall) for name, wall in f["walls"].items() if "position" in wall]
        moved = []
        for i, step in enumerate(parts["position/step"][()]):
            position, arrays, cells, _ = _poly(folder / entries[2 * i][3])
            np.testing.assert_array_equal(position, parts["position/value"][i])
            np.testing.assert_array_equal(arrays["velocity"], parts["velocity/value"][i])
            np.testing.assert_array_equal(arrays["parked"], parts["parked/value"][i])
            np.testing.assert_array_equal(arrays["radius"], parts["radius"][()])
            np.testing.assert_array_equal(arrays["id"], np.arange(len(position)))
            corners, wall_arrays, triangles, data = _poly(folder / entries[2 * i + 1][3])
            standing = [(k, wall["position/value"][list(wall["position/step"][()]).index(step)])
                        for k, (_, wall) in enumerate(walls) if step in wall["position/step"][()]]
            expected = np.concatenate([c for _, c in standing]) if standing else np.zeros((0, 3))
            np.testing.assert_array_equal(corners, expected)
            assert triangles == len(expected) // 3
            if standing:
                ids = np.concatenate([np.full(len(c) // 3, k) for k, c in standing])
                np.testing.assert_array_equal(wall_arrays["wall_id"], ids)
                names = data.GetCellData().GetAbstractArray("wall")
                assert names.GetValue(0) == walls[standing[0][0]][0]
            moved.append(corners)
    if case in ("lift", "drum"):  # the moving walls move in the frames ParaView shows
        assert len(moved[1]) and np.abs(moved[1] - moved[0]).max() > 1e-3
    if case == "lift":  # the tube removed: the last frames show no wall
        assert len(moved[-1]) == 0


@pytest.mark.parametrize("case, name", [("heap", "heap_profile"), ("lift", "heap_profile"),
                                        ("hopper", "discharge_curve"), ("drum", "drum_snapshot")])
def test_each_kind_draws_its_plot(runs, case, name):
    out, _ = runs[case]
    data = (out / "plots" / f"{name}.png").read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000
    assert [p.name for p in (out / "plots").iterdir()] == [f"{name}.png"]


def test_the_lines_drawn_are_the_fits():
    heap_block = {"angle_of_repose_deg": 30.0, "angle_window_m": [0.01, 0.03],
                  "profile": {"r_m": [0.0, 0.01, 0.02, 0.03, 0.04], "h_m": [0.04, 0.035, 0.025, 0.015, 0.005]}}
    a, slope, r_fit = flank_line(heap_block)
    assert slope == pytest.approx(-np.tan(np.radians(30.0))) and r_fit.tolist() == [0.02, 0.03]
    assert a == pytest.approx(np.mean(np.array([0.025, 0.015]) - slope * r_fit))
    assert flank_line({**heap_block, "angle_of_repose_deg": None}) is None


def test_the_discharge_line_is_the_fitted_rate(runs):
    block = runs["hopper"][1]["discharge"]
    t, m = np.asarray(block["time_s"]), np.asarray(block["discharged_kg"])
    ends, line = steady_line(block)
    assert ends.tolist() == block["steady_window_s"]
    # engine.observables.discharge.steady_mass_flow's own line: 20%-80% of what left, least squares
    fit = (m >= 0.2 * m[-1]) & (m <= 0.8 * m[-1])
    slope, intercept = np.polyfit(t[fit], m[fit], 1)
    assert block["mass_flow_kg_s"] == pytest.approx(slope, rel=1e-9)
    np.testing.assert_allclose(line, intercept + slope * ends, rtol=1e-9)


class Recorded(KindFrames):
    def append(self, sim):
        self.taken.append(sim.time_s)
        self.last_step = sim.steps


@pytest.mark.parametrize("interval_s, expected", [(0.01, list(range(11))), (0.03, [0, 3, 6, 9, 10]),
                                                  (0.025, [0, 2, 5, 7, 10])])
def test_frames_are_taken_at_the_samples_nearest_their_schedule_and_at_the_end(tmp_path, interval_s, expected):
    frames = Recorded(tmp_path / FRAMES_FILE, interval_s, 0.01)
    frames.taken = []
    for k in range(11):  # samples every 0.01 s, as run_scene offers them (t = 0 included)
        frames(SimpleNamespace(time_s=k * 0.01, steps=100 + 7 * k))
    frames.finish(SimpleNamespace(time_s=0.1, steps=170))
    assert np.allclose(frames.taken, np.array(expected) * 0.01)
    assert not (tmp_path / FRAMES_FILE).exists()  # nothing written by the schedule itself


def test_the_service_lists_and_serves_a_kinds_plot_and_paraview_files(tmp_path):
    from service import artifacts, auth
    from service.settings import Settings

    with LiveServer(Settings(data_dir=tmp_path / ".runout")) as server:
        store = server.app.state.store
        with server.client(auth.issue_key(store, "team-a")) as client:
            body = kind_body("hopper")
            response = client.post("/v1/simulations", json=body)
            assert response.status_code == 202, response.text
            job = response.json()
            root = server.app.state.settings.resolved_artifacts_dir
            held = store.claim(job["id"], "test-worker", lease_s=60, max_attempts=3)
            out = artifacts.attempt_dir(root, job["id"], held.attempt)
            summary = run_request(SimulationRequest.model_validate(body), out)
            artifacts.publish(root, job["id"], held.attempt)
            assert store.finish(job["id"], "test-worker", held.attempt, "succeeded", result=summary)
            links = client.get(f"/v1/simulations/{job['id']}").json()["links"]
            assert set(links["plots"]) == {"discharge_curve"} and "paraview_zip" in links
            png = client.get(links["plots"]["discharge_curve"])
            assert png.status_code == 200 and png.content.startswith(PNG)
            archive = client.get(links["paraview_zip"])
            assert archive.status_code == 200
            (tmp_path / "p.zip").write_bytes(archive.content)
            names = zipfile.ZipFile(tmp_path / "p.zip").namelist()
            assert "paraview/scene.pvd" in names and "paraview/walls_000000.vtp" in names
            assert "paraview/particles_000000.vtp" in names
