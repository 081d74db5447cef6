"""ParaView frames written while the run goes on (runout.writers.vtk_ahead) are moved into
place only where they are the files the end would write, so the sidecar is that of writing
at the end, byte for byte; otherwise the end writes every frame; and no staging folder
outlives the job, written, failed or resumed (the resumed job:
tests/runout/test_streamed_frames.py)."""

import os

import pytest

from api_schemas import SimulationRequest
from engine.errors import Cancelled
from runout.pipeline import run_request
from runout.writers import vtk
from runout.writers.h5md import read_result_h5
from runout.writers.vtk_ahead import STAGE_DIR, ParaViewAhead
from tests.runout.scenes import tiny


def paraview_files(folder):
    folder = folder / vtk.PARAVIEW_DIR
    return {name: (folder / name).read_bytes() for name in sorted(os.listdir(folder))}


def body_with_particles():
    body = tiny(outputs=["runout", "fields", "particles"])
    body["run"].update(end_time_s=0.1, stop_at_rest=False)
    return body


def test_a_run_moves_its_frames_into_place_and_they_are_the_end_s(tmp_path, monkeypatch):
    adopted = []
    real = ParaViewAhead.adopt

    def counted(self, out_dir, kind, times_s, made_from):
        names = real(self, out_dir, kind, times_s, made_from)
        adopted.append((kind, None if names is None else len(names)))
        return names

    monkeypatch.setattr(ParaViewAhead, "adopt", counted)
    run_request(SimulationRequest.model_validate(body_with_particles()), tmp_path / "run")
    record = read_result_h5(tmp_path / "run" / "result.h5")
    assert adopted == [("particles", len(record.trajectories.time_s)), ("fields", len(record.fields.times_s))]
    assert not (tmp_path / "run" / STAGE_DIR).exists()
    monkeypatch.setattr(ParaViewAhead, "adopt", real)
    vtk.write_paraview(record, tmp_path / "end")  # every frame written from the result file
    assert paraview_files(tmp_path / "run") == paraview_files(tmp_path / "end")


def test_frames_that_are_not_the_series_are_written_again(make_record, tmp_path):
    record = make_record(trajectories=True)
    f, tr = record.fields, record.trajectories
    channel = record.channel
    ahead = ParaViewAhead(tmp_path / "ahead", fields=(f.y_m, f.z_m, vtk.fields_plane_x_m(channel["width_m"]), 1.0),
                          radius_m=tr.radius_m)
    assert vtk._peak_min_density_kg_m3(record) != 1.0  # the field frames' mask is not the end's
    for t in range(len(f.times_s)):
        ahead.append_fields(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t])
    for t in range(len(tr.time_s) - 1):  # one particle frame short
        ahead.append_particles(tr.time_s[t], tr.position_m[t], tr.velocity_m_s[t], tr.angular_velocity_rad_s[t])
    record.paraview_ahead = ahead
    vtk.write_paraview(record, tmp_path / "ahead")
    record.paraview_ahead = None
    vtk.write_paraview(record, tmp_path / "end")
    assert paraview_files(tmp_path / "ahead") == paraview_files(tmp_path / "end")
    assert not (tmp_path / "ahead" / STAGE_DIR).exists()


def test_a_staged_frame_is_the_frame_written_at_the_end(make_record, tmp_path):
    record = make_record(trajectories=False)
    f = record.fields
    mask = vtk._peak_min_density_kg_m3(record)
    ahead = ParaViewAhead(tmp_path / "ahead", fields=(f.y_m, f.z_m, vtk.fields_plane_x_m(record.channel["width_m"]), mask))
    for t in range(len(f.times_s)):
        ahead.append_fields(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t])
    assert ahead.adopt(tmp_path / "other", "fields", f.times_s[:-1],
                       (f.y_m, f.z_m, vtk.fields_plane_x_m(record.channel["width_m"]), mask)) is None  # a frame more
    record.paraview_ahead = ahead
    vtk.write_paraview(record, tmp_path / "ahead")
    assert ahead.times["fields"] == []  # adopted
    record.paraview_ahead = None
    vtk.write_paraview(record, tmp_path / "end")
    assert paraview_files(tmp_path / "ahead") == paraview_files(tmp_path / "end")


def test_a_cancelled_run_leaves_no_staged_frames(tmp_path):
    stage = tmp_path / "run" / STAGE_DIR
    staged = []

    def cancel_once_frames_are_staged():
        staged.append(stage.is_dir() and any(stage.iterdir()))
        return staged[-1]

    with pytest.raises(Cancelled):
        run_request(SimulationRequest.model_validate(body_with_particles()), tmp_path / "run",
                    should_cancel=cancel_once_frames_are_staged)
    assert staged[-1]  # cancelled with frames in the stage
    assert not stage.exists()


def test_an_earlier_attempt_s_staged_frames_are_not_this_run_s(tmp_path):
    stale = tmp_path / "run" / STAGE_DIR
    stale.mkdir(parents=True)
    (stale / vtk.FIELD_PATTERN.format(index=0)).write_bytes(b"an earlier attempt's frame")
    run_request(SimulationRequest.model_validate(body_with_particles()), tmp_path / "run")
    assert not stale.exists()
    record = read_result_h5(tmp_path / "run" / "result.h5")
    vtk.write_paraview(record, tmp_path / "end")
    assert paraview_files(tmp_path / "run") == paraview_files(tmp_path / "end")
