"""`runout run` end to end on a tiny scene: files, contract paths, what-was-asked, errors."""

import json

import h5py
import numpy as np
import pytest

from engine.errors import Cancelled
from runout.interfaces.cli import main
from runout.pipeline import run_request
from api_schemas import SimulationRequest

from .scenes import tiny

CONTRACT = [
    "column.particle_count", "column.total_mass_kg", "column.height_m", "column.aspect_ratio",
    "contact.collision_time_s", "contact.restitution",
    "numerics.dt_s", "numerics.steps", "numerics.max_overlap_ratio",
    "runout.final_m", "runout.time_s", "runout.length_m", "runout.mass_fraction",
    "peaks.vy.value_m_s", "peaks.vy.time_s", "peaks.vy.y_m", "peaks.vy.z_m",
    "peaks.vz.value_m_s", "peaks.vz.time_s", "peaks.vz.y_m", "peaks.vz.z_m",
    "cost.wall_time_s", "cost.particle_steps", "cost.particle_steps_per_s", "cost.compile_time_s",
]


def lookup(tree, path):
    for part in path.split("."):
        tree = tree[part]
    return tree


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("run")
    scene = base / "scene.json"
    scene.write_text(json.dumps(tiny()))
    out = base / "out"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    return out


def test_run_writes_all_files_with_the_contract_paths(tiny_run):
    summary = json.loads((tiny_run / "result.json").read_text())
    for path in CONTRACT:
        assert lookup(summary, path) is not None, path
    assert summary["column"]["particle_count"] == 60
    assert summary["numerics"]["dt_s"] == pytest.approx(summary["contact"]["collision_time_s"] / 50)
    assert len(summary["runout"]["time_s"]) == len(summary["runout"]["length_m"]) == 5  # 0..0.2 s
    assert summary["cost"]["particle_steps"] == 60 * summary["numerics"]["steps"]
    assert summary["accuracy"]["estimates"] is None and "no error estimate" in summary["accuracy"]["note"]
    for name in ("runout", "profiles", "velocity_vy", "velocity_vz"):
        assert (tiny_run / "plots" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with h5py.File(tiny_run / "result.h5", "r") as h5:
        assert "fields" in h5 and "h5md" in h5
        np.testing.assert_allclose(h5["observables/runout_m/value"][()], summary["runout"]["length_m"])


def test_paraview_fields_and_channel_match_result_h5(tiny_run):
    """The streamed fields reach ParaView: every .vti frame fields.pvd lists equals
    result.h5's, and channel.vtp spans the scene's channel with its gate."""
    import xml.etree.ElementTree as ET

    vtk = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    entries = ET.parse(tiny_run / "paraview" / "fields.pvd").getroot().findall("Collection/DataSet")
    channel = tiny()["scene"]["channel"]
    with h5py.File(tiny_run / "result.h5", "r") as h5:
        fields = h5["fields"]
        assert [float(e.get("timestep")) for e in entries] == fields["time_s"][()].tolist()
        nz, ny = fields["density_kg_m3"].shape[1:]
        for frame, entry in enumerate(entries):
            reader = vtk.vtkXMLImageDataReader()
            reader.SetFileName(str(tiny_run / "paraview" / entry.get("file")))
            reader.Update()
            image = reader.GetOutput()
            assert image.GetDimensions() == (1, ny, nz)
            assert image.GetOrigin()[0] == channel["width_m"] / 2
            for name in ("density_kg_m3", "vy_m_s", "vz_m_s"):
                np.testing.assert_array_equal(
                    vtk_to_numpy(image.GetPointData().GetArray(name)).reshape(nz, ny),
                    fields[name][frame])
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(tiny_run / "paraview" / "channel.vtp"))
    reader.Update()
    walls = reader.GetOutput()
    assert walls.GetNumberOfPolys() == 6
    np.testing.assert_allclose(walls.GetBounds(), (0, channel["width_m"], 0, channel["length_m"],
                                                   0, channel["height_m"]))


def test_only_what_was_asked_is_computed_and_stored(tmp_path):
    req = SimulationRequest.model_validate(tiny(outputs=["runout"]))
    summary = run_request(req, tmp_path)
    assert summary["peaks"] is None and summary["profiles"] is None and summary["fields"] is None
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        assert "fields" not in h5 and "profiles" not in h5 and "particles" not in h5
    assert not (tmp_path / "plots" / "velocity_vy.png").exists()


def test_trajectories_when_asked_with_paraview_sidecar(tmp_path):
    body = tiny(outputs=["runout", "particles"])
    body["run"]["trajectory_interval_s"] = 0.1
    summary = run_request(SimulationRequest.model_validate(body), tmp_path)
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        pos = h5["particles/all/position/value"]
        assert pos.shape == (3, 60, 3)  # t = 0, 0.1, 0.2
    assert summary["column"]["particle_count"] == 60
    assert list((tmp_path / "paraview").glob("*.pvd"))


def test_companion_and_ensemble_give_error_estimates(tmp_path):
    body = tiny(outputs=["runout", "peaks"])
    body["run"].update(companion_run=True, seeds=[2, 3])
    summary = run_request(SimulationRequest.model_validate(body), tmp_path)
    est = summary["accuracy"]["estimates"]
    assert est["time_step"]["runout_m"] >= 0.0
    assert est["seed_spread"]["seeds"] == 3 and est["seed_spread"]["runout_m"] > 0.0
    assert summary["cost"]["runs"] == 4


def test_cancellation_between_chunks(tmp_path):
    req = SimulationRequest.model_validate(tiny())
    with pytest.raises(Cancelled):
        run_request(req, tmp_path, should_cancel=lambda: True)
    assert not (tmp_path / "result.json").exists()


def test_bad_scene_exits_2_naming_the_field(tmp_path, capsys):
    body = tiny()
    body["scene"]["particles"]["psd"]["radius_m"] = -0.01
    scene = tmp_path / "bad.json"
    scene.write_text(json.dumps(body))
    with pytest.raises(SystemExit) as exc:
        main(["run", str(scene), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "scene.particles.psd.radius_m" in err


def test_column_that_does_not_fit_is_refused(tmp_path, capsys):
    body = tiny()
    body["scene"]["particles"]["count"] = 5000
    scene = tmp_path / "big.json"
    scene.write_text(json.dumps(body))
    with pytest.raises(SystemExit) as exc:
        main(["run", str(scene), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "scene.particles.count" in capsys.readouterr().err


def test_unstable_dt_is_refused(tmp_path, capsys):
    body = tiny()
    body["run"]["dt_fraction_of_tc"] = 1.0
    scene = tmp_path / "dt.json"
    scene.write_text(json.dumps(body))
    with pytest.raises(SystemExit) as exc:
        main(["run", str(scene), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "largest allowed dt" in capsys.readouterr().err


def test_presets_list_and_print(capsys):
    assert main(["presets"]) == 0
    listed = capsys.readouterr().out
    for name in ("paper-mono-a1.1", "paper-poly-a1.1", "paper-mono-a2.2", "paper-poly-a2.2"):
        assert name in listed
    assert main(["presets", "paper-mono-a2.2"]) == 0
    body = json.loads(capsys.readouterr().out)
    assert SimulationRequest.model_validate(body).scene.particles.count == 1000


def test_h5_observables_carry_steps_and_times(tiny_run):
    summary = json.loads((tiny_run / "result.json").read_text())
    with h5py.File(tiny_run / "result.h5", "r") as h5:
        step = h5["observables/runout_m/step"][()]
        time = h5["observables/runout_m/time"][()]
    assert step[-1] == summary["numerics"]["collapse_steps"] + summary["numerics"]["settling_steps"]
    np.testing.assert_allclose(time, summary["runout"]["time_s"])
    assert np.all(np.diff(step) > 0)


def test_fields_without_peaks_still_get_their_velocity_maps(tmp_path):
    summary = run_request(SimulationRequest.model_validate(tiny(outputs=["runout", "fields"])), tmp_path)
    assert summary["peaks"] is None and summary["fields"]["stored"]  # null, not absent (issue 11)
    assert (tmp_path / "plots" / "velocity_vy.png").exists()
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        assert "fields" in h5


class Crash(Exception):
    """Stands for a worker killed mid-run."""


def test_a_run_resumed_from_its_checkpoint_equals_an_uninterrupted_one(tmp_path):
    from worker.checkpoint import Checkpointer

    body = tiny(outputs=["runout", "profiles", "fields", "peaks"])
    body["run"]["seeds"] = [2]  # two engine runs: the checkpoint must know which one it is in
    request = SimulationRequest.model_validate(body)
    whole = run_request(request, tmp_path / "whole", write_files=False)

    ckpt = Checkpointer(tmp_path / "job.checkpoint", interval_s=0.0)  # at every output stop

    def crash_after_a_few_checkpoints():
        if ckpt.saved >= 6:  # second run (seed 2) is under way: fail between chunks
            raise Crash
        return False

    with pytest.raises(Crash):
        run_request(request, tmp_path / "a", write_files=False, checkpoint=ckpt,
                    should_cancel=crash_after_a_few_checkpoints)
    saved = ckpt.load()
    assert saved is not None and saved.in_progress is not None
    assert saved.run_index == 1 and len(saved.outcomes["main"]) == 1  # inside the ensemble run
    resumed = run_request(request, tmp_path / "b", write_files=False,
                          checkpoint=Checkpointer(ckpt.path, interval_s=3600.0))
    assert resumed["cost"]["resumed_from_checkpoint_at_s"] > 0.0
    for key in ("time_s", "length_m", "final_m"):
        assert resumed["runout"][key] == whole["runout"][key]
    assert resumed["peaks"] == whole["peaks"]
    assert resumed["accuracy"]["estimates"] == whole["accuracy"]["estimates"]
    assert resumed["numerics"]["steps"] == whole["numerics"]["steps"]
    assert resumed["numerics"]["energy"] == whole["numerics"]["energy"]


def test_an_unreadable_checkpoint_is_ignored(tmp_path):
    from worker.checkpoint import Checkpointer

    path = tmp_path / "job.checkpoint"
    path.write_bytes(b"not a pickle")
    summary = run_request(SimulationRequest.model_validate(tiny(outputs=["runout"])), tmp_path,
                          write_files=False, checkpoint=Checkpointer(path, 3600.0))
    assert summary["cost"]["resumed_from_checkpoint_at_s"] is None


def test_the_cli_applies_the_service_limits_unless_told_not_to(tmp_path, monkeypatch, capsys):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(tiny(outputs=["runout", "fields"])))
    monkeypatch.setenv("RUNOUT_MAX_OUTPUT_BYTES", "1000")
    with pytest.raises(SystemExit) as refused:
        main(["run", str(scene), "--out", str(tmp_path / "no"), "--quiet"])
    assert refused.value.code == 2
    err = capsys.readouterr().err
    assert "bytes stored" in err and "--ignore-limits" in err and "allowed at most 1000" in err
    assert not (tmp_path / "no").exists()
    assert main(["run", str(scene), "--out", str(tmp_path / "yes"), "--quiet", "--ignore-limits"]) == 0
    assert (tmp_path / "yes" / "result.h5").is_file()
