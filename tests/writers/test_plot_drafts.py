"""Velocity maps drawn ahead while the run goes on (runout.plot_drafts) are written only
where they were drawn from the inputs the end would draw from, so the files are those of
drawing at the end, byte for byte; a draft gone stale (a later peak, a denser frame) is
drawn again; a draft still being drawn at the end is ended and the map drawn there; and no
drawing child or file outlives the job."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from api_schemas import SimulationRequest
from engine.observables.peaks import PeakTracker
from runout.pipeline import run_request
from runout.plot_drafts import DRAFT_AFTER_S, PlotDrafts
from runout.writers import plots
from runout.writers.h5md import read_result_h5
from tests.runout.scenes import tiny

MAPS = ("velocity_vy.png", "velocity_vz.png")


def drafted_then_drawn(record, tmp_path, *, change=None, wait=True):
    """Feed the record's frames to PlotDrafts as the observers would; optionally `change`
    the stored series afterwards; write the plots with the drafts (once they are drawn,
    if `wait`) and without them."""
    f = record.fields
    tracker = PeakTracker(f.y_m, f.z_m, 0.0)
    drafts = PlotDrafts(f.y_m, f.z_m, None)
    for t in range(len(f.times_s)):
        tracker.add(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t])
        drafts.offer(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t], tracker.table(),
                     tracker.max_density_kg_m3)
    record.peaks = tracker.table()
    if change is not None:
        change(record)
    if wait:
        drafts.wait()
    used = []
    real = drafts.png_for
    drafts.png_for = lambda inputs: used.append(real(inputs) is not None) or real(inputs)
    record.drafts = drafts
    plots.write_plots(record, tmp_path / "ahead", processes=2)
    drafts.close()
    for draft in drafts._drafts.values():
        assert draft.pid is None and draft.shared.closed
    record.drafts = None
    plots.write_plots(record, tmp_path / "end")
    return used


def test_a_map_drawn_ahead_is_the_map_drawn_at_the_end(make_record, tmp_path):
    record = make_record(trajectories=False)
    assert record.fields.times_s[-1] - DRAFT_AFTER_S > max(p["time_s"] for p in record.summary["peaks"].values())
    assert drafted_then_drawn(record, tmp_path) == [True, True]
    for name in MAPS:
        assert (tmp_path / "ahead/plots" / name).read_bytes() == (tmp_path / "end/plots" / name).read_bytes()


def test_a_stale_draft_is_drawn_again(make_record, tmp_path):
    """A denser last frame moves the mask's threshold: both drafts are stale."""
    def denser_last_frame(record):
        f = record.fields
        density = np.array(f.density_kg_m3)
        density[-1] *= 1.5
        f.density_kg_m3 = density

    record = make_record(trajectories=False)
    assert drafted_then_drawn(record, tmp_path, change=denser_last_frame) == [False, False]
    for name in MAPS:
        assert (tmp_path / "ahead/plots" / name).read_bytes() == (tmp_path / "end/plots" / name).read_bytes()


def test_a_draft_still_being_drawn_at_the_end_is_ended_and_drawn_there(make_record, tmp_path, monkeypatch):
    def slow(fig):
        time.sleep(60)
        return real_png(fig)

    real_png = plots.png_bytes
    monkeypatch.setattr(plots, "png_bytes", slow)  # what the drafts' children render with
    record = make_record(trajectories=False)
    assert drafted_then_drawn(record, tmp_path, wait=False) == [False, False]  # ended, not waited for
    for name in MAPS:
        assert (tmp_path / "ahead/plots" / name).read_bytes() == (tmp_path / "end/plots" / name).read_bytes()


def test_a_run_writes_its_drafts_and_leaves_no_child_behind(tmp_path, monkeypatch):
    used, drafts = [], []
    real = PlotDrafts.png_for

    def ready_then_used(self, inputs):  # waits: the test must not depend on the machine's speed
        self.wait()
        drafts.append(self)
        used.append(real(self, inputs) is not None)
        return real(self, inputs)

    monkeypatch.setattr(PlotDrafts, "png_for", ready_then_used)
    body = tiny()
    body["run"].update(end_time_s=1.0, stop_at_rest=False)  # the densest frame at 0.5 s
    summary = run_request(SimulationRequest.model_validate(body), tmp_path / "run", plot_processes=2)
    assert used == [True, True]
    for draft in drafts[0]._drafts.values():
        assert draft.pid is None and draft.shared.closed
    # the same maps drawn afresh from the result file
    record = read_result_h5(tmp_path / "run" / "result.h5")
    record.peaks = summary["peaks"]
    plots.write_plots(record, tmp_path / "again")
    for name in MAPS:
        assert (tmp_path / "run/plots" / name).read_bytes() == (tmp_path / "again/plots" / name).read_bytes()


KILLED_MID_RUN = """
import os, signal
from engine.observables.peaks import PeakTracker
from runout.plot_drafts import PlotDrafts
from tests.writers.conftest import synthetic_record
f = synthetic_record(trajectories=False).fields
tracker, drafts = PeakTracker(f.y_m, f.z_m, 0.0), PlotDrafts(f.y_m, f.z_m, None)
for t in range(len(f.times_s)):
    tracker.add(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t])
    drafts.offer(f.times_s[t], f.density_kg_m3[t], f.vy_m_s[t], f.vz_m_s[t], tracker.table(),
                 tracker.max_density_kg_m3)
assert all(d.pid is not None for d in drafts._drafts.values()) and len(drafts._drafts) == 2
os.killpg(0, signal.SIGKILL)  # the job killed outright with its drafts, still drawing
"""


def test_a_job_killed_outright_leaves_no_draft_behind(tmp_path):
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = dict(os.environ, TMPDIR=str(temp))
    proc = subprocess.run([sys.executable, "-c", KILLED_MID_RUN], env=env, capture_output=True, text=True,
                          timeout=120, start_new_session=True, check=False)  # own group: killpg spares pytest
    assert proc.returncode == -9, proc.stderr
    assert list(temp.iterdir()) == []  # nothing written where a temporary file would go


@pytest.mark.parametrize("stale", [False, True])
def test_with_every_map_drafted_the_profiles_child_is_forked_before_the_maps_are_read(
        make_record, tmp_path, monkeypatch, stale):
    """The end of a run waits for the slower of its two plot processes: where the maps were
    drawn ahead, the profiles' child starts before this process reads the stored densities
    to compare the maps with their drafts; maps stale after all are split the same way."""
    events = []
    real_fork, real_maps = plots._draw_in_child, plots._velocity_map_tasks
    monkeypatch.setattr(plots, "_draw_in_child",
                        lambda tasks: events.append([t.path.name for t in tasks]) or real_fork(tasks))
    monkeypatch.setattr(plots, "_velocity_map_tasks",
                        lambda *args: events.append("maps read") or real_maps(*args))

    def denser_last_frame(record):
        density = np.array(record.fields.density_kg_m3)
        density[-1] *= 1.5
        record.fields.density_kg_m3 = density

    record = make_record(trajectories=False)
    used = drafted_then_drawn(record, tmp_path, change=denser_last_frame if stale else None)
    assert used == [not stale, not stale]
    # the write with the drafts, then the serial one without (no child, maps read)
    assert events == [["profiles.png"], "maps read", *([["velocity_vz.png"]] if stale else []), "maps read"]
    for name in ("profiles.png", "runout.png", *MAPS):
        assert (tmp_path / "ahead/plots" / name).read_bytes() == (tmp_path / "end/plots" / name).read_bytes()
