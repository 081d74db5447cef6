"""Plots: valid PNGs, and only those the record's outputs allow."""

import math
import os
import subprocess
import sys
import textwrap
import threading

import pytest

from runout.writers import plots
from runout.writers.plots import plot_velocity_maps, write_plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000  # a rendered figure, not an empty canvas


def test_all_plots_for_a_full_record(make_record, tmp_path):
    written = write_plots(make_record(trajectories=False), tmp_path)
    assert written == ["plots/runout.png", "plots/profiles.png",
                       "plots/velocity_vy.png", "plots/velocity_vz.png"]
    for relative in written:
        _assert_png(tmp_path / relative)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(
        r.split("/")[1] for r in written)  # nothing else (no temporary files)


def test_only_runout_when_nothing_else_was_requested(make_record, tmp_path):
    written = write_plots(make_record(profiles=False, fields=False, trajectories=False), tmp_path)
    assert written == ["plots/runout.png"]
    assert [p.name for p in (tmp_path / "plots").iterdir()] == ["runout.png"]


def test_fields_without_peak_table_give_no_velocity_maps(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    del record.summary["peaks"]
    assert write_plots(record, tmp_path) == ["plots/runout.png"]


def test_undefined_peak_component_is_skipped(make_record, tmp_path):
    record = make_record(profiles=False, trajectories=False)
    peaks = {"vy": record.summary["peaks"]["vy"],
             "vz": {"value_m_s": math.nan, "time_s": None, "y_m": None, "z_m": None}}
    written = plot_velocity_maps(record, peaks, tmp_path / "vy.png", tmp_path / "vz.png")
    assert written == [tmp_path / "vy.png"]
    _assert_png(tmp_path / "vy.png")
    assert not (tmp_path / "vz.png").exists()


def test_velocity_maps_need_fields(make_record, tmp_path):
    record = make_record(fields=False, trajectories=False)
    with pytest.raises(ValueError, match="fields"):
        plot_velocity_maps(record, {}, tmp_path / "vy.png", tmp_path / "vz.png")


def test_degenerate_records_still_plot(make_record, tmp_path):
    """One output time, an empty channel, settling-only times: no crash, valid PNGs."""
    record = make_record(trajectories=False)
    keep = [0]
    record.times_s = record.times_s[keep] - 0.1  # before release
    for name in ("runout_m", "front_m", "furthest_m"):
        setattr(record, name, getattr(record, name)[keep])
    record.energies = {}
    record.profiles.height_m = record.profiles.height_m[keep] * 0.0
    fields = record.fields
    fields.times_s = fields.times_s[keep]
    for name in ("density_kg_m3", "vy_m_s", "vz_m_s"):
        setattr(fields, name, getattr(fields, name)[keep])
    record.summary["peaks"]["vy"]["time_s"] = record.summary["peaks"]["vz"]["time_s"] = 0.0
    written = write_plots(record.validate(), tmp_path)
    assert len(written) == 4
    for relative in written:
        assert (tmp_path / relative).read_bytes()[:8] == PNG_MAGIC


def test_a_failed_child_leaves_its_plots_to_the_parent(make_record, tmp_path, monkeypatch):
    """write_plots(processes=2) forks a child for the velocity maps; where it fails, the
    parent draws them again and the files are the serial write's."""
    parent = os.getpid()
    real = plots._velocity_map

    def fails_in_the_child(*args):
        if os.getpid() != parent:
            raise RuntimeError("the child's drawing failed")
        return real(*args)

    serial = plots.write_plots(make_record(trajectories=False), tmp_path / "serial")
    monkeypatch.setattr(plots, "_velocity_map", fails_in_the_child)
    written = plots.write_plots(make_record(trajectories=False), tmp_path / "parallel", processes=2)
    assert written == serial
    for relative in written:
        assert (tmp_path / "parallel" / relative).read_bytes() == (tmp_path / "serial" / relative).read_bytes()


def test_meanwhile_runs_once_in_this_process_while_the_child_draws(make_record, tmp_path):
    """write_plots' `meanwhile` (write_all's ParaView files) runs in the calling process,
    after its own plots, once with a plot child and once without; the plots are the same."""
    for processes in (1, 2):
        calls = []

        def meanwhile():
            out = tmp_path / f"p{processes}" / "plots"
            calls.append((os.getpid(), sorted(p.name for p in out.iterdir() if p.suffix == ".png")))

        written = plots.write_plots(make_record(trajectories=False), tmp_path / f"p{processes}", processes,
                                    meanwhile=meanwhile)
        assert [pid for pid, _ in calls] == [os.getpid()]
        assert {"runout.png", "profiles.png"} <= set(calls[0][1])  # this process's plots came first
    for relative in written:
        assert (tmp_path / "p2" / relative).read_bytes() == (tmp_path / "p1" / relative).read_bytes()


def test_after_frames_runs_while_the_child_draws_unless_the_child_reads_the_frames(
        make_record, tmp_path, monkeypatch):
    """write_all writes result.h5, which completes and closes the frames file, in
    write_plots' `after_frames`: beside the child when none of its plots reads the frames
    (its maps were drawn ahead, or the fields are in memory), after it otherwise."""
    events = []
    real_wait = os.waitpid
    monkeypatch.setattr(plots.os, "waitpid", lambda pid, flags: events.append("child") or real_wait(pid, flags))
    for streamed in (False, True):
        events.clear()
        record = make_record(trajectories=False)
        if streamed:
            record.frames = object()  # the fields in a frames file: the child's maps read it
        plots.write_plots(record, tmp_path / str(streamed), 2, after_frames=lambda: events.append("after"))
        assert events == (["child", "after"] if streamed else ["after", "child"])


def test_a_failing_after_frames_still_waits_for_the_child(make_record, tmp_path, monkeypatch):
    reaped = []
    real_wait = os.waitpid
    monkeypatch.setattr(plots.os, "waitpid", lambda pid, flags: reaped.append(pid) or real_wait(pid, flags))

    def fails():
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        plots.write_plots(make_record(trajectories=False), tmp_path, 2, after_frames=fails)
    assert len(reaped) == 1  # no child left drawing after the failure


def test_plots_drawn_after_the_warm_up_are_those_drawn_cold(tmp_path):
    """`runout run` draws a throwaway figure beside its step loop (plots.warm_up); the
    plots after it are byte for byte a cold process's. Fresh interpreters: this one has
    drawn long ago."""
    code = textwrap.dedent("""
        import sys
        from pathlib import Path
        from runout.writers import plots
        from tests.writers.conftest import synthetic_record
        if sys.argv[1] == "warm":
            plots.warm_up()
        print(plots.write_plots(synthetic_record(trajectories=False), Path(sys.argv[2])))
    """)
    for mode in ("cold", "warm"):
        done = subprocess.run([sys.executable, "-c", code, mode, str(tmp_path / mode)],
                              capture_output=True, text=True, timeout=120, check=False)
        assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in (tmp_path / "cold" / "plots").iterdir())
    assert names == ["profiles.png", "runout.png", "velocity_vy.png", "velocity_vz.png"]
    for name in names:
        assert (tmp_path / "warm/plots" / name).read_bytes() == (tmp_path / "cold/plots" / name).read_bytes()


def test_no_child_is_forked_while_a_thread_of_this_process_draws():
    """warm_up draws in a thread beside the run's while the observers' thread may fork a
    drawing child: a fork waits until the drawing is done (plots._FORK_LOCK), else the
    child would inherit matplotlib's drawing lock held and wait on it for ever."""
    forked = []
    with plots._FORK_LOCK:  # as warm_up holds it while it draws
        thread = threading.Thread(target=lambda: forked.append(plots.run_in_child(lambda: None)))
        thread.start()
        thread.join(0.3)
        assert forked == []
    thread.join(30)
    assert len(forked) == 1
    assert os.waitpid(forked[0], 0)[1] == 0


@pytest.mark.parametrize("block_bytes", [1, 48, plots.READ_BLOCK_BYTES])
def test_the_series_maximum_read_in_blocks_is_the_frame_by_frame_one(monkeypatch, block_bytes):
    """max_over_frames reads blocks of frames: the same value as nanmax a frame at a time,
    frames without a finite value left out (NaN, infinities), whatever the block."""
    import numpy as np

    def frame_by_frame(series):
        tops = [np.nanmax(series[t]) for t in range(len(series)) if np.any(np.isfinite(series[t]))]
        return float(max(tops)) if tops else math.nan

    monkeypatch.setattr(plots, "READ_BLOCK_BYTES", block_bytes)
    rng = np.random.default_rng(7)
    for _ in range(100):
        series = rng.normal(size=(int(rng.integers(1, 7)), 3, 2))
        for value, share in ((np.nan, 0.5), (np.inf, 0.05), (-np.inf, 0.05)):
            series[rng.random(series.shape) < share] = value
        expected, got = frame_by_frame(series), plots.max_over_frames(series)
        assert got == expected or (math.isnan(got) and math.isnan(expected))
    assert math.isnan(plots.max_over_frames(np.full((2, 2, 2), np.nan)))
