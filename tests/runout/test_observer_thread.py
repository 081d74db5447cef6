"""The observers measure each frame on a helper thread beside the step loop
(runout.observers): the series must be those of the snapshots the triggers saw, in frame
order; a helper's error must fail the run; a pickle (a checkpoint) taken while frames are
pending must hold them all; the snapshots waiting are bounded; and once a run is over no
helper thread is left and the GIL's switch interval is what it was."""

import pickle
import sys
import threading
import time

import h5py
import numpy as np
import pytest

from api_schemas import SimulationRequest
from engine.column import Trigger, run_collapse
from engine.observables import coarse_grain, profiles, runout
from engine.observables.energy import kinetic_energy_j, potential_energy_j
from runout import observers as observers_module
from runout.observers import MAX_PENDING_FRAMES, Observers
from runout.pipeline import prepared_column, request_channel, simulate
from runout.plan import plan
from runout.writers.h5frames import FrameStream

from .scenes import tiny


def request(**run) -> SimulationRequest:
    body = tiny(outputs=["runout", "profiles", "fields", "peaks", "particles"])
    body["run"].update(run)
    return SimulationRequest.model_validate(body)


def observed_column(req, stream=None):
    column = prepared_column(req, plan(req), req.run.seed)
    return column, Observers(req, column.sim, request_channel(req), req.computes_fields, stream=stream)


def helper_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("observers")]


def test_the_series_are_those_of_the_snapshots_the_triggers_saw_in_frame_order(tmp_path):
    req = request(end_time_s=0.2, output_interval_s=0.02, stop_at_rest=False)
    stream = FrameStream(tmp_path / "frames.h5")
    column, obs = observed_column(req, stream)
    seen = []
    interval = sys.getswitchinterval()
    report = run_collapse(column, request_channel(req), req.run.end_time_s,
                          [Trigger(req.run.output_interval_s, obs.output),
                           Trigger(req.run.output_interval_s, seen.append)])
    assert report.stop_reason == "end_time"
    obs.drain()
    assert helper_threads() == [] and sys.getswitchinterval() == interval
    assert len(seen) == len(obs.times) > 5
    assert obs.times == [s.time_s for s in seen]
    width = request_channel(req).width_m
    for k, snap in enumerate(seen):
        assert obs.runout[k] == runout.mass_quantile_runout(snap.position_m, snap.radius_m, snap.mass_kg,
                                                            obs.mass_fraction)
        assert obs.front[k] == runout.connected_front(snap.position_m, snap.radius_m, obs.contact_tol)
        assert obs.energy["kinetic_j"][k] == kinetic_energy_j(snap.mass_kg, snap.velocity_m_s, obs.inertia,
                                                              snap.angular_velocity_rad_s)
        assert obs.energy["potential_j"][k] == potential_energy_j(snap.mass_kg, snap.position_m[:, 2],
                                                                  column.sim.gravity_m_s2)
        np.testing.assert_array_equal(obs.profile_heights[k], profiles.free_surface_profile(
            snap.position_m, snap.radius_m, obs.y_edges, width))
        f = coarse_grain.gaussian_fields(snap.position_m, snap.velocity_m_s, snap.mass_kg, obs.field_y,
                                         obs.field_z, width, obs.grid.kernel_width_m, obs.grid.cutoff_multiple)
        np.testing.assert_array_equal(obs.field_series().vy_m_s[k], f.vy_m_s)
    stream.close()


def test_a_failure_on_the_helper_thread_fails_the_run(tmp_path):
    req = request(end_time_s=0.2, output_interval_s=0.02)
    stream = FrameStream(tmp_path / "frames.h5")
    h5py.File(stream.path, "w").close()
    stream.file = h5py.File(stream.path, "r")  # every frame written to it fails on the helper
    with pytest.raises(Exception) as failure:
        simulate(req, plan(req), req.run.seed, outputs_stored=True, stream=stream)
    assert any(entry.name == "append_fields" for entry in failure.traceback)
    assert helper_threads() == []
    stream.close()


_real_measure = Observers._measure


def _slow_measure(self, snap):
    time.sleep(0.05)
    _real_measure(self, snap)


def test_a_pickle_taken_while_frames_are_pending_holds_every_frame(monkeypatch):
    req = request(end_time_s=0.1, output_interval_s=0.02)
    column, obs = observed_column(req)
    monkeypatch.setattr(Observers, "_measure", _slow_measure)
    for _ in range(3):
        obs.output(column.sim.snapshot())
    assert len(obs.runout) < 3  # still pending on the helper
    copy = pickle.loads(pickle.dumps(obs))
    assert len(copy.runout) == len(copy.times) == 3 == len(copy.energy["kinetic_j"])
    assert helper_threads() == []  # pickling drained and stopped it


def test_the_snapshots_waiting_for_the_helper_are_bounded(monkeypatch):
    req = request(end_time_s=0.1, output_interval_s=0.02)
    column, obs = observed_column(req)
    gate = threading.Event()
    most = []
    real_submit = Observers._submit

    def submit(self, measure, snap):
        real_submit(self, lambda s: (gate.wait(0.02), measure(s)), snap)
        most.append(len(self._pending))

    monkeypatch.setattr(observers_module.Observers, "_submit", submit)
    for _ in range(3 * MAX_PENDING_FRAMES):
        obs.output(column.sim.snapshot())
    gate.set()
    obs.drain()
    assert max(most) == MAX_PENDING_FRAMES
    assert len(obs.runout) == 3 * MAX_PENDING_FRAMES
