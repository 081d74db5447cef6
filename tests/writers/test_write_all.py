"""write_all: every artifact, relative paths, and result.json strictly last."""

import json

import h5py
import pytest

import runout.writers as writers


def test_writes_every_artifact(make_record, tmp_path):
    record = make_record()
    artifacts = writers.write_all(record, tmp_path)
    assert artifacts == {
        "result_h5": "result.h5",
        "plot_runout": "plots/runout.png",
        "plot_profiles": "plots/profiles.png",
        "plot_velocity_vy": "plots/velocity_vy.png",
        "plot_velocity_vz": "plots/velocity_vz.png",
        "paraview_pvd": "paraview/particles.pvd",
        "paraview_fields_pvd": "paraview/fields.pvd",
        "paraview_channel": "paraview/channel.vtp",
        "peaks_csv": "peaks.csv",
        "runout_csv": "runout.csv",
        "result_json": "result.json",
    }
    for relative in artifacts.values():
        assert (tmp_path / relative).is_file()
    assert json.loads((tmp_path / "result.json").read_text()) == record.summary
    with h5py.File(tmp_path / "result.h5", "r") as root:
        assert "particles" in root and "fields" in root and "profiles" in root


def test_minimal_record_gives_minimal_artifacts(make_record, tmp_path):
    record = make_record(profiles=False, fields=False, trajectories=False)
    artifacts = writers.write_all(record, tmp_path)
    assert artifacts == {"result_h5": "result.h5", "plot_runout": "plots/runout.png",
                         "runout_csv": "runout.csv", "result_json": "result.json"}
    assert not (tmp_path / "paraview").exists()


def test_result_json_comes_after_everything_else(make_record, tmp_path, monkeypatch):
    record = make_record()
    existing_when_json_written = []
    real = writers.write_result_json

    def spy(path, summary):
        existing_when_json_written.extend(
            p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
        return real(path, summary)

    monkeypatch.setattr(writers, "write_result_json", spy)
    artifacts = writers.write_all(record, tmp_path)
    others = {v for k, v in artifacts.items() if k != "result_json"}
    assert others <= set(existing_when_json_written)
    assert "result.json" not in existing_when_json_written


def test_failure_before_the_end_leaves_no_result_json(make_record, tmp_path, monkeypatch):
    def broken(record, out_dir, processes=1, meanwhile=None, after_frames=None):
        raise OSError("disk full")

    monkeypatch.setattr(writers, "write_plots", broken)
    (tmp_path / "result.json").write_text("{}")  # left by an earlier attempt
    with pytest.raises(OSError, match="disk full"):
        writers.write_all(make_record(fields=False, trajectories=False), tmp_path)
    assert not (tmp_path / "result.json").exists()
