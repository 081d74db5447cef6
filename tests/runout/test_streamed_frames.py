"""Field and particle frames are streamed into result.h5, not held in memory (issue 10).

The files must be what an in-memory run would write, a resumed job's file must equal an
uninterrupted one's frame for frame, a failed run must leave no partial file, and the
state a run carries (what a checkpoint pickles) must not grow with the frame count.
"""

import h5py
import numpy as np
import pytest

from api_schemas import SimulationRequest
from worker.checkpoint import Checkpointer
from runout.pipeline import FRAMES_FILE, run_request
from runout.writers.vtk import PARAVIEW_DIR, STAGE_DIR

from .scenes import tiny

STREAMED = ["runout", "profiles", "fields", "peaks", "particles"]


def request(**run):
    body = tiny(outputs=STREAMED)
    body["run"].update(run)
    return SimulationRequest.model_validate(body)


def datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


class Crash(Exception):
    pass


def test_frames_are_extendable_chunked_datasets_and_match_the_peak_table(tmp_path):
    summary = run_request(request(), tmp_path)
    with h5py.File(tmp_path / "result.h5", "r") as f:
        grid = f["fields/vy_m_s"]
        assert grid.maxshape[0] is None and grid.chunks[0] == 1
        assert f["particles/all/position/value"].maxshape[0] is None
        n_out = f["observables/runout_m/time"].shape[0]
        assert grid.shape[0] == n_out == f["fields/time_s"].shape[0]
        vy = grid[()]
        dense = f["fields/density_kg_m3"][()] > 0.1 * 0.6 * 2000
    assert np.nanmax(np.where(dense, vy, np.nan)) == summary["peaks"]["vy"]["value_m_s"]
    assert not (tmp_path / FRAMES_FILE).exists()


def test_a_resumed_job_writes_the_same_frames_as_an_uninterrupted_one(tmp_path):
    req = request(end_time_s=0.3, output_interval_s=0.02)
    run_request(req, tmp_path / "whole")

    ckpt = Checkpointer(tmp_path / "job.checkpoint", interval_s=0.0)
    after = []

    def crash_a_few_frames_after_the_last_checkpoint():
        if ckpt.saved >= 3:
            ckpt.interval_s = float("inf")
            after.append(1)
            if len(after) > 12:  # at least one chunk per output stop: frames past the checkpoint
                raise Crash
        return False

    with pytest.raises(Crash):
        run_request(req, tmp_path / "a", checkpoint=ckpt, should_cancel=crash_a_few_frames_after_the_last_checkpoint)
    assert ckpt.frames_path.exists()  # kept for the next attempt
    with h5py.File(ckpt.frames_path, "r") as f:
        written = f["fields/time_s"].shape[0]
    saved = ckpt.load()  # reopens the frames file and drops what came after the checkpoint
    assert written > saved.in_progress.observers.stream.counts["fields"]
    saved.in_progress.observers.stream.close()
    resumed = run_request(req, tmp_path / "b", checkpoint=Checkpointer(ckpt.path, interval_s=3600.0))
    assert resumed["cost"]["resumed_from_checkpoint_at_s"] > 0.0
    whole, again = datasets(tmp_path / "whole" / "result.h5"), datasets(tmp_path / "b" / "result.h5")
    assert whole.keys() == again.keys()
    for name in whole:
        numeric = np.asarray(whole[name]).dtype.kind in "fc"
        assert np.array_equal(whole[name], again[name], equal_nan=numeric), name
    # the ParaView frames: written during the uninterrupted run, from the stored series in
    # the resumed one (it staged none), the same bytes; no staging folder left by either
    sidecar = {run: {f.name: f.read_bytes() for f in sorted((tmp_path / run / PARAVIEW_DIR).iterdir())}
               for run in ("whole", "b")}
    assert sidecar["whole"] and sidecar["whole"] == sidecar["b"]
    assert not any((tmp_path / run / STAGE_DIR).exists() for run in ("whole", "a", "b"))
    Checkpointer(ckpt.path, 1.0).clear()
    assert not ckpt.frames_path.exists()


def test_a_failed_run_leaves_no_partial_file(tmp_path):
    calls = []

    def fail_in_the_collapse():
        calls.append(1)
        if len(calls) > 40:
            raise Crash
        return False

    with pytest.raises(Crash):
        run_request(request(end_time_s=0.3, output_interval_s=0.01), tmp_path, should_cancel=fail_in_the_collapse)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("outputs", [["runout", "fields"], ["runout", "particles"]])
def test_the_state_a_run_carries_does_not_grow_with_its_frames(tmp_path, outputs):
    """What a checkpoint pickles at the last output stop, for 5 and for 40 frames."""
    sizes = {}
    for frames in (5, 40):
        body = tiny(outputs=outputs)
        body["run"].update(end_time_s=0.2, output_interval_s=0.2 / frames)
        ckpt = Checkpointer(tmp_path / f"{frames}.checkpoint", interval_s=0.0)
        run_request(SimulationRequest.model_validate(body), tmp_path / str(frames), checkpoint=ckpt)
        sizes[frames] = ckpt.path.stat().st_size
        ckpt.clear()
    one_field_frame = 3 * 8 * (int(0.3 / 0.004) + 2) * (int(0.15 / 0.004) + 2)
    one_particle_frame = 9 * 8 * 60
    smallest_frame = min(one_field_frame, one_particle_frame)
    # 35 more frames held in memory would add 35 frames; the scalar series add ~0.4 kB a frame
    assert sizes[40] - sizes[5] < 0.25 * 35 * smallest_frame


def test_a_stream_left_open_by_a_killed_process_reopens_from_its_checkpoint_state(tmp_path):
    """A worker killed while its frames file is open: the next attempt must reopen it."""
    import pickle
    import subprocess
    import sys

    state = tmp_path / "state.pickle"
    code = f"""
import os, pickle, numpy as np
from runout.writers.h5frames import FrameStream
s = FrameStream({str(tmp_path / 'frames.h5')!r})
y, z = np.linspace(0, 1, 5), np.linspace(0, 1, 4)
for i in range(3):
    s.append_fields(0.1 * i, y, z, *(np.full((4, 5), float(i)),) * 3)
open({str(state)!r}, "wb").write(pickle.dumps(s))
s.append_fields(0.3, y, z, *(np.full((4, 5), 3.0),) * 3)  # after the checkpoint
os._exit(0)  # killed: no close
"""
    subprocess.run([sys.executable, "-c", code], check=True)
    stream = pickle.loads(state.read_bytes())
    try:
        assert stream.file["fields/time_s"].shape == (3,)  # the frame after the checkpoint is dropped
        assert stream.file["fields/vy_m_s"][2, 0, 0] == 2.0
    finally:
        stream.close()


def test_a_stream_makes_its_file_on_first_use_and_never_after_it_is_closed(tmp_path):
    """The file (and h5py) wait for the first frame, off the run's own thread; a stream
    pickled before any frame reopens a file all the same; a closed one stays closed."""
    import pickle
    import subprocess
    import sys

    from runout.writers.h5frames import FrameStream

    code = ("import sys; from runout.writers.h5frames import FrameStream; "
            f"s = FrameStream({str(tmp_path / 'lazy.h5')!r}); "
            "import os; assert not os.path.exists(s.path); assert 'h5py' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)

    unused = FrameStream(tmp_path / "unused.h5")
    unused.discard()
    assert not unused.path.exists()

    early = FrameStream(tmp_path / "early.h5")
    assert not early.path.exists()
    restored = pickle.loads(pickle.dumps(early))  # a checkpoint before the first frame
    try:
        assert restored.path.exists() and restored.counts == {"fields": 0, "particles": 0}
        y, z = np.linspace(0, 1, 5), np.linspace(0, 1, 4)
        restored.append_fields(0.0, y, z, *(np.zeros((4, 5)),) * 3)
        assert restored.file["fields/time_s"].shape == (1,)
    finally:
        restored.close()
        early.close()
    assert restored.file is None and early.file is None  # not made again, not emptied
    with h5py.File(restored.path, "r") as f:
        assert f["fields/time_s"].shape == (1,)


def test_a_crash_right_after_the_first_checkpoint_resumes_identically(tmp_path):
    """The first checkpoint comes after the release's output (a checkpoint at step 0 would
    resume as a fresh start and record t = 0 twice: found by a family kill test)."""
    req = request(end_time_s=0.2, output_interval_s=0.02)
    whole = run_request(req, tmp_path / "whole")
    ckpt = Checkpointer(tmp_path / "job.checkpoint", interval_s=0.0)

    def crash_after_the_first_checkpoint():
        if ckpt.saved >= 1:
            raise Crash
        return False

    with pytest.raises(Crash):
        run_request(req, tmp_path / "a", checkpoint=ckpt, should_cancel=crash_after_the_first_checkpoint)
    assert ckpt.load().in_progress.steps_since_release > 0
    resumed = run_request(req, tmp_path / "b", checkpoint=Checkpointer(ckpt.path, interval_s=3600.0))
    assert resumed["runout"]["time_s"] == whole["runout"]["time_s"]
    assert resumed["runout"]["length_m"] == whole["runout"]["length_m"]
