"""Velocity maps drawn ahead, beside the step loop, so that the end of a run does not wait
for them.

A velocity map shows the frame of its component's peak, and a collapse reaches its peaks
long before its deposit stops (paper-mono-a1.1: v_z at 0.2 s and v_y at 0.3 s of a run
that stops at about 1.2-1.5 s). So once a frame has held a component's peak, and the
series' largest density (the scale of the map's mask) has stood, for DRAFT_AFTER_S of
simulated time, a helper thread draws that map from the frame in memory. At the end `runout.writers.plots` computes the
map's inputs from the stored series (`VelocityMapInputs.digest`: the frame's arrays, the
peak, the mask's threshold, the seed paper's line) and writes the draft only where they
are the draft's, so the file is bitwise the one it would draw; otherwise it draws as
before. A later peak or a denser frame makes the draft stale, and it is drawn again, at
most MAX_DRAFTS times a component. Drawing ahead takes the free core's time, not the
run's: about 0.4-0.9 s of the seed case's wall time (docs/benchmarks.md section o).
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .gil import restore_switch_interval, shorten_switch_interval

#: Simulated time a frame must have held a peak before its map is drawn ahead.
DRAFT_AFTER_S = 0.2
#: Most maps drawn ahead for one component in one run.
MAX_DRAFTS = 2
COMPONENTS = ("vy", "vz")


class PlotDrafts:
    """The velocity maps of one run drawn ahead (fed by the observers' thread)."""

    def __init__(self, y_m: np.ndarray, z_m: np.ndarray, seed_lines: dict[str, str] | None):
        self.y_m = np.array(y_m, dtype=np.float64)
        self.z_m = np.array(z_m, dtype=np.float64)
        self.seed_lines = seed_lines
        self._peak_frames: dict[str, tuple] = {}  # component -> (time_s, values, density, peak)
        self._drafts: dict[str, tuple[tuple, Future]] = {}  # component -> (what it drew, (digest, png))
        self._drawn = {c: 0 for c in COMPONENTS}
        self._max_density_kg_m3 = math.nan  # the largest density so far, and since when
        self._max_density_since_s = math.nan
        self._helper: ThreadPoolExecutor | None = None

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
        if not math.isfinite(max_density_kg_m3):
            return
        if max_density_kg_m3 != self._max_density_kg_m3:  # the mask's scale moved
            self._max_density_kg_m3, self._max_density_since_s = max_density_kg_m3, time_s
        if time_s - self._max_density_since_s < DRAFT_AFTER_S:
            return
        from .writers.plots import MIN_DENSITY_FRACTION

        threshold = MIN_DENSITY_FRACTION * max_density_kg_m3
        for component, (peak_time, values, dens, peak) in self._peak_frames.items():
            state = (peak_time, threshold)
            drafted = self._drafts.get(component)
            if (time_s - peak_time < DRAFT_AFTER_S or (drafted is not None and drafted[0] == state)
                    or self._drawn[component] >= MAX_DRAFTS):
                continue
            self._drawn[component] += 1
            line = self.seed_lines.get(component) if self.seed_lines else None
            self._drafts[component] = (state, self._submit(component, peak, peak_time, values, dens,
                                                           threshold, line))

    def _submit(self, component, peak, time_s, values, density, threshold, line) -> Future:
        if self._helper is None:
            self._helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="plot-drafts")
            shorten_switch_interval()  # the run's thread gets the GIL back promptly
        return self._helper.submit(_draw, component, peak, time_s, self.y_m, self.z_m, values, density,
                                   threshold, line)

    def png_for(self, inputs) -> bytes | None:
        """The PNG drawn ahead from exactly these inputs (plots.VelocityMapInputs), or None;
        waits for a draft still being drawn."""
        drafted = self._drafts.get(inputs.component)
        if drafted is None:
            return None
        try:
            digest, png = drafted[1].result()
        except Exception:  # noqa: BLE001 (a draft that failed is drawn again at the end, which reports it)
            return None
        return png if digest == inputs.digest() else None

    def close(self) -> None:
        """Wait for the drafts being drawn and stop the helper thread (idempotent)."""
        if self._helper is not None:
            self._helper.shutdown(wait=True)
            self._helper = None
            restore_switch_interval()

    def __getstate__(self) -> dict:
        raise TypeError("PlotDrafts do not pickle: a checkpoint drops them")


def _draw(component, peak, time_s, y_m, z_m, values, density, threshold, line) -> tuple[str, bytes]:
    from .writers.plots import VelocityMapInputs, png_bytes, velocity_map_figure

    inputs = VelocityMapInputs(component, peak, time_s, y_m, z_m, values, density, threshold, line)
    return inputs.digest(), png_bytes(velocity_map_figure(inputs))
