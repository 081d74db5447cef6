"""Velocity maps drawn ahead, beside the step loop, so that the end of a run does not wait
for them.

A velocity map shows the frame of its component's peak, and a collapse reaches its peaks
long before its deposit stops (paper-mono-a1.1: v_z at 0.2 s and v_y at 0.3 s of a run
that stops at about 1.2-1.5 s). So once a frame has held a component's peak, and the
series' largest density (the scale of the map's mask) has stood, for DRAFT_AFTER_S of
simulated time, a forked process draws that map from the frame in memory. At the end `runout.writers.plots` computes the
map's inputs from the stored series (`VelocityMapInputs.digest`: the frame's arrays, the
peak, the mask's threshold, the seed paper's line) and writes the draft only where they
are the draft's, so the file is bitwise the one it would draw; otherwise it draws as
before. A later peak or a denser frame makes the draft stale, and it is drawn again, at
most MAX_DRAFTS times a component.

A process, not a thread: matplotlib holds the GIL through its drawing, C parts included,
and a drawing thread slowed the step loop by more than the drafts saved at the end
(docs/benchmarks.md, "Why the product path is as it is: plots: two processes, maps drawn ahead").
The observers' thread forks once the plotting module is
imported (never mid-import), and the child only draws from the arrays it was given into
anonymous memory shared with the run's process (no file: a job killed outright leaves
nothing behind, where a temporary file was left), then leaves with os._exit: it touches
no lock, file or thread of the run's. Where there is no fork, nothing is drawn ahead.
"""

from __future__ import annotations

import math
import mmap
import os
import signal
from dataclasses import dataclass

import numpy as np

#: Simulated time a frame must have held a peak before its map is drawn ahead.
DRAFT_AFTER_S = 0.2
#: Most maps drawn ahead for one component in one run.
MAX_DRAFTS = 2
COMPONENTS = ("vy", "vz")
#: Bytes of shared memory a draft may fill (a map's PNG is about 80 kB; only the pages
#: written are ever backed). A larger PNG is not drafted: the end draws it.
DRAFT_CAPACITY = 16 << 20
_LENGTH = 8  # the PNG's length, little-endian, before its bytes


@dataclass
class _Draft:
    state: tuple  # (peak frame's time, mask threshold) it was drawn for
    digest: str  # of its VelocityMapInputs
    pid: int | None  # the drawing child, until reaped
    shared: mmap.mmap  # where the child writes the PNG (anonymous, shared with the child)
    png: bytes | None = None


class PlotDrafts:
    """The velocity maps of one run drawn ahead (fed by the observers' thread)."""

    def __init__(self, y_m: np.ndarray, z_m: np.ndarray, seed_lines: dict[str, str] | None):
        self.y_m = np.array(y_m, dtype=np.float64)
        self.z_m = np.array(z_m, dtype=np.float64)
        self.seed_lines = seed_lines
        self._peak_frames: dict[str, tuple] = {}  # component -> (time_s, values, density, peak)
        self._drafts: dict[str, _Draft] = {}
        self._drawn = {c: 0 for c in COMPONENTS}
        self._max_density_kg_m3 = math.nan  # the largest density so far, and since when
        self._max_density_since_s = math.nan

    def offer(self, time_s: float, density: np.ndarray, vy: np.ndarray, vz: np.ndarray,
              peaks: dict, max_density_kg_m3: float) -> None:
        """One frame, after the peak table took it in: keep it if it holds a peak now, and
        draw the maps whose peak frames are old enough and not drawn as they stand."""
        time_s = float(time_s)
        for component, values in (("vy", vy), ("vz", vz)):
            peak = peaks.get(component) or {}
            if peak.get("time_s") == time_s:
                self._peak_frames[component] = (time_s, np.array(values, dtype=np.float64),
                                                np.array(density, dtype=np.float64), dict(peak))
        if not math.isfinite(max_density_kg_m3) or not hasattr(os, "fork"):
            return
        if max_density_kg_m3 != self._max_density_kg_m3:  # the mask's scale moved
            self._max_density_kg_m3, self._max_density_since_s = max_density_kg_m3, time_s
        if time_s - self._max_density_since_s < DRAFT_AFTER_S:
            return
        from .writers.plots import MIN_DENSITY_FRACTION, VelocityMapInputs

        threshold = MIN_DENSITY_FRACTION * max_density_kg_m3
        for component, (peak_time, values, dens, peak) in self._peak_frames.items():
            state = (peak_time, threshold)
            drafted = self._drafts.get(component)
            if (time_s - peak_time < DRAFT_AFTER_S or (drafted is not None and drafted.state == state)
                    or self._drawn[component] >= MAX_DRAFTS):
                continue
            self._drawn[component] += 1
            if drafted is not None:
                _end(drafted)
            line = self.seed_lines.get(component) if self.seed_lines else None
            inputs = VelocityMapInputs(component, peak, peak_time, self.y_m, self.z_m, values, dens,
                                       threshold, line)
            self._drafts[component] = _draw_in_child(inputs, state)

    def png_for(self, inputs) -> bytes | None:
        """The PNG drawn ahead from exactly these inputs (plots.VelocityMapInputs), or None.
        A draft still being drawn is ended and drawn at the end instead: at nice 19 on a
        worker whose cores are busy with other jobs it could take arbitrarily long."""
        draft = self._drafts.get(inputs.component)
        if draft is None:
            return None
        _collect(draft, wait=False)
        return draft.png if draft.digest == inputs.digest() else None

    def drafted(self, component: str) -> bool:
        """Whether a map of `component` was drawn ahead (or is being drawn): a hint, before
        its inputs are read to compare (png_for decides)."""
        return component in self._drafts

    def wait(self) -> None:
        """Wait until every draft is drawn (for a caller that can afford it, as the tests)."""
        for draft in self._drafts.values():
            _collect(draft)

    def close(self) -> None:
        """End every drawing child (the plots are written, or never will be), reap it and
        remove its file (idempotent)."""
        for draft in self._drafts.values():
            _end(draft)

    def __getstate__(self) -> dict:
        raise TypeError("PlotDrafts do not pickle: a checkpoint drops them")


def _draw_in_child(inputs, state: tuple) -> _Draft:
    """Fork a child that draws `inputs` into shared memory and leaves at once."""
    from .writers.plots import png_bytes, run_in_child, velocity_map_figure

    shared = mmap.mmap(-1, DRAFT_CAPACITY)  # anonymous and shared: the child's writes are ours
    parent = os.getpid()

    def draw() -> None:
        os.nice(19)  # idle time only: the run's threads come first on a busy core
        png = png_bytes(velocity_map_figure(inputs))
        if os.getppid() != parent or len(png) > DRAFT_CAPACITY - _LENGTH:
            raise SystemExit(1)  # the run's process is gone, or the map does not fit
        shared[_LENGTH:_LENGTH + len(png)] = png
        shared[:_LENGTH] = len(png).to_bytes(_LENGTH, "little")

    return _Draft(state, inputs.digest(), run_in_child(draw), shared)


def _collect(draft: _Draft, *, wait: bool = True) -> None:
    """Reap the draft's child (waiting for it, or ending it if it has not finished) and
    keep its PNG if it drew one."""
    if draft.pid is None:
        return
    pid, status = os.waitpid(draft.pid, 0 if wait else os.WNOHANG)
    if pid == 0:  # still drawing
        _end(draft)
        return
    draft.pid = None
    if status == 0:
        length = int.from_bytes(draft.shared[:_LENGTH], "little")
        draft.png = draft.shared[_LENGTH:_LENGTH + length] or None
    draft.shared.close()


def _end(draft: _Draft) -> None:
    """End the draft's child if it is still drawing, reap it, free its memory."""
    if draft.pid is not None:
        try:
            os.kill(draft.pid, signal.SIGKILL)
        except ProcessLookupError:  # already gone; reaped below
            pass
        os.waitpid(draft.pid, 0)
        draft.pid = None
    draft.shared.close()
