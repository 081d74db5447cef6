"""PNG plots of a run: run-out against time, lateral profiles, peak velocity maps.

The profiles and velocity maps follow the seed paper's Figures 3-4 and 5-6. Figures are
built with `matplotlib.figure.Figure` and rendered by the Agg canvas directly, never
through pyplot: no GUI backend is touched, no global figure state leaks between jobs in
a long-running worker, and the host process's own matplotlib backend is left alone.
"""

from __future__ import annotations

import hashlib
import io
import math
import numbers
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from api_schemas.presets import seed_case
from api_schemas.seed_reference import SeedCase
from runout.record import FieldSeries, RunRecord
from runout.writers.atomic import atomic_write, atomic_write_bytes

PLOTS_DIR = "plots"
DPI = 130
#: Grid cells with density below this fraction of the series' maximum are masked white.
MIN_DENSITY_FRACTION = 0.05
#: Most profiles drawn (evenly spaced in profile change, first and last included).
PROFILE_COUNT = 11

TIME_LABEL = "time since release t [s]"
DISTANCE_LABEL = "distance from back wall [m]"
# viridis without its pale-yellow end, which vanishes on a white background
_TIME_CMAP = ListedColormap(
    matplotlib.colormaps["viridis"](np.linspace(0.0, 0.88, 256)), name="time"
)


#: How every figure is rendered: PNG at DPI, cropped to its contents.
SAVE_OPTIONS = {"dpi": DPI, "format": "png", "bbox_inches": "tight", "pad_inches": 0.12}


def _save(fig: Figure, path: str | os.PathLike) -> Path:
    """Render `fig` to a PNG at `path` atomically, cropped to its contents."""
    return atomic_write(path, lambda temp: fig.savefig(temp, **SAVE_OPTIONS))


def png_bytes(fig: Figure) -> bytes:
    """The PNG `_save` would write for `fig`, in memory."""
    buffer = io.BytesIO()
    fig.savefig(buffer, **SAVE_OPTIONS)
    return buffer.getvalue()


#: Held while a thread of this process draws beside others (warm_up) and around each fork
#: (run_in_child): a child forked mid-drawing would inherit matplotlib's drawing lock held
#: by a thread it does not have, and its own drawing would wait on it for ever.
_FORK_LOCK = threading.Lock()


def warm_up() -> None:
    """Draw a small throwaway figure in memory. matplotlib's first drawing in a process
    builds its mathtext parser (the profiles' title) and finds and loads its fonts, 0.03-0.05 s
    of the plots a run draws at its end; `runout run` does it beside its step loop, and
    the plot children forked later inherit the result (runout.interfaces.cli_common)."""
    fig = Figure(figsize=(2.0, 1.5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="L")
    ax.set_title("$h(y)$")
    ax.set_xlabel(TIME_LABEL)
    _footnote(fig, ax, "seed")
    ax.legend(loc="best")
    with _FORK_LOCK:
        png_bytes(fig)


def _colorbar(fig: Figure, ax, mappable, label: str, **options):
    """A colour bar exactly as tall as `ax` (which may be shrunk by an equal aspect)."""
    colorbar = fig.colorbar(mappable, cax=ax.inset_axes([1.015, 0.0, 0.022, 1.0]), **options)
    colorbar.set_label(label)
    return colorbar


def _geometry_figure(extent_y_m: float, extent_z_m: float) -> tuple[Figure, object]:
    """A wide figure whose single axes shows (y, z) at true scale (long thin channel)."""
    width_in = 10.0
    ratio = extent_z_m / max(extent_y_m, 1e-12)
    fig = Figure(figsize=(width_in, float(np.clip(0.8 * width_in * ratio + 1.2, 2.4, 7.5))))
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    return fig, ax


def _seed_of(record: RunRecord) -> SeedCase | None:
    """The seed paper's values when the record's request runs a seed preset's scene."""
    return seed_case(record.request) if isinstance(record.request, dict) else None


def _footnote(fig: Figure, ax, text: str) -> None:
    """One line of small grey text under `ax` (kept inside the tight bounding box)."""
    ax.annotate(text, xy=(0.0, 0.0), xycoords="axes fraction", xytext=(0, -42),
                textcoords="offset points", ha="left", va="top", fontsize="small", color="0.3",
                annotation_clip=False)


def _reservoir_length_m(record: RunRecord) -> float | None:
    """The gate position from the request, when the request names it."""
    try:
        return float(record.channel["reservoir_length_m"])
    except (KeyError, TypeError, ValueError):
        return None


def _mass_fraction(record: RunRecord) -> float | None:
    try:
        return float(record.summary["runout"]["mass_fraction"])
    except (KeyError, TypeError, ValueError):
        return None


#: The run-out plot's axes in figure coordinates (left, bottom, width, height): where
#: matplotlib's constrained layout put them for the seed's case. Fixed, because that
#: layout took a fifth of the figure's drawing (40 ms) at the end of every run
#: (docs/benchmarks.md, "Why the product path is as it is: plots: two processes, maps drawn ahead");
#: the crop to the contents (SAVE_OPTIONS) keeps any
#: longer label in the picture all the same.
RUNOUT_AXES = (0.069, 0.165, 0.926, 0.778)


def plot_runout(record: RunRecord, path: str | os.PathLike) -> Path:
    """Run-out L(t), the connected front and the furthest surface against time; for a seed
    preset's scene also the seed paper's L (read at t = 1 s) and where the difference is
    explained."""
    return _save(runout_figure(record), path)


def runout_figure(record: RunRecord) -> Figure:
    """The figure of `plot_runout`, not yet rendered."""
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    ax.set_position(RUNOUT_AXES)
    fraction = _mass_fraction(record)
    quantile = f" ({fraction:.0%} of mass)" if fraction is not None else ""
    ax.plot(record.times_s, record.runout_m, color="C0", lw=2.2, label=f"run-out L{quantile}")
    ax.plot(record.times_s, record.front_m, color="C1", lw=1.5, ls="--",
            label="front of connected mass")
    ax.plot(record.times_s, record.furthest_m, color="C2", lw=1.2, ls=":",
            label="furthest particle surface")
    gate_m = _reservoir_length_m(record)
    if gate_m is not None:
        ax.axhline(gate_m, color="0.5", lw=0.8, ls="-.", label=f"gate ({gate_m:g} m)")
    if len(record.runout_m):
        ax.annotate(
            f"final L = {record.runout_m[-1]:.3f} m",
            xy=(record.times_s[-1], record.runout_m[-1]),
            xytext=(-8, 7), textcoords="offset points", ha="right", color="C0",
        )
    seed = _seed_of(record)
    if seed is not None:
        ax.plot([seed.runout_at_s], [seed.runout_m], marker="D", ms=7, mfc="white", mec="C3",
                mew=1.6, ls="none", label=f"seed paper: L = {seed.runout_m:.3f} m at "
                f"t = {seed.runout_at_s:g} s")
        ax.set_xlim(left=min(0.0, float(np.min(record.times_s, initial=0.0))))
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(DISTANCE_LABEL)
    ax.set_ylim(bottom=0.0)
    ax.set_title("Run-out against time")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    if seed is not None:
        _footnote(fig, ax, seed.summary_line())
        ax.set_title(f"Run-out against time (the seed paper's case {seed.preset})")
    return fig


def _profile_indices(times_s: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Output indices from release on, evenly spaced in how much the profile has changed.

    Spacing by the accumulated change |h_k - h_(k-1)| rather than by time puts most curves
    in the collapse (the first second) instead of on top of the settled deposit; the first
    and last profiles are always included.
    """
    candidates = np.flatnonzero(times_s >= 0.0)
    if candidates.size == 0:
        candidates = np.arange(len(times_s))
    heights = np.nan_to_num(height_m[candidates])
    change = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(heights, axis=0)).sum(axis=1))])
    count = min(PROFILE_COUNT, candidates.size)
    if change[-1] > 0.0:
        picks = np.searchsorted(change, np.linspace(0.0, change[-1], count))
    else:
        picks = np.round(np.linspace(0, candidates.size - 1, count)).astype(int)
    picks = np.unique(np.concatenate([[0], np.minimum(picks, candidates.size - 1),
                                      [candidates.size - 1]]))
    return candidates[picks]


def plot_profiles(record: RunRecord, path: str | os.PathLike) -> Path:
    """Width-averaged free-surface profiles h(y) at a selection of times (seed Figs. 3-4).

    Colour is time on a true (linear) scale: each curve is coloured cmap(norm(t)) with a
    continuous `Normalize` from the first to the last drawn time, and the colour bar has
    ticks at round times, with a short mark at each drawn time. For a seed preset's scene
    the seed paper's H (at the back wall) and L (on the floor) are marked.
    """
    fig, _ = profiles_figure(record)
    return _save(fig, path)


def profiles_figure(record: RunRecord):
    """(figure, time colour bar) of `plot_profiles`, not yet rendered. The profile lines
    have gid "profile" and are drawn in time order."""
    profiles = record.profiles
    if profiles is None:
        raise ValueError("record has no profiles")
    indices = _profile_indices(record.times_s, profiles.height_m)
    heights, times = profiles.height_m[indices], record.times_s[indices]
    seed = _seed_of(record)
    occupied_y = profiles.y_m[np.any(np.nan_to_num(heights) > 0.0, axis=0)]
    y_max = min(1.1 * occupied_y.max(), profiles.y_m[-1]) if occupied_y.size else profiles.y_m[-1]
    h_top = float(np.nanmax(heights, initial=0.0))
    if seed is not None:
        y_max = min(max(y_max, 1.1 * seed.runout_m), profiles.y_m[-1])
        h_top = max(h_top, seed.height_m)
    h_max = 1.12 * h_top or 1.0
    fig, ax = _geometry_figure(y_max, h_max)

    norm = time_norm(times)
    for t, h in zip(times, heights):
        ax.plot(profiles.y_m, h, color=_TIME_CMAP(norm(t)), lw=1.6, gid="profile",
                label=f"t = {t:.2f} s")
    gate_m = _reservoir_length_m(record)
    if gate_m is not None:
        ax.axvline(gate_m, color="0.5", lw=0.8, ls="-.")
        ax.annotate("gate", xy=(gate_m, h_max), xytext=(3, -12), textcoords="offset points",
                    color="0.4")
    if seed is not None:
        ax.plot([0.0], [seed.height_m], marker=">", ms=9, mfc="white", mec="C3", mew=1.6,
                ls="none", clip_on=False, zorder=5)
        ax.plot([seed.runout_m], [0.0], marker="^", ms=9, mfc="white", mec="C3", mew=1.6,
                ls="none", clip_on=False, zorder=5)
        label = dict(textcoords="offset points", color="C3", fontsize="small", zorder=6,
                     bbox=dict(fc="white", ec="none", alpha=0.85, pad=1.0))
        ax.annotate("seed H", xy=(0.0, seed.height_m), xytext=(9, -12), **label)
        ax.annotate("seed L", xy=(seed.runout_m, 0.0), xytext=(6, 4), **label)
        _footnote(fig, ax, f"{seed.summary_line()}; ours: H = "
                  f"{_summary_value(record, 'column', 'height_m')}, final L = "
                  f"{_summary_value(record, 'runout', 'final_m')}")
    ax.set_xlim(0.0, y_max)
    ax.set_ylim(0.0, h_max)
    ax.set_xlabel("y [m]")
    ax.set_ylabel("h [m]")
    ax.set_title("Lateral profiles $h(y)$, width-averaged")
    ax.grid(alpha=0.3)
    mappable = ScalarMappable(norm=norm, cmap=_TIME_CMAP)
    colorbar = _colorbar(fig, ax, mappable, "t [s]")
    colorbar.locator = MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10])
    colorbar.update_ticks()
    colorbar.ax.hlines(times, 0.0, 1.0, colors="white", lw=0.7)  # the drawn times
    return fig, colorbar


def time_norm(times_s: np.ndarray) -> Normalize:
    """A linear colour scale over [first, last] time (a flat range gets a 1 s span)."""
    low, high = float(np.min(times_s)), float(np.max(times_s))
    if not high > low:
        low, high = low - 0.5, high + 0.5
    return Normalize(vmin=low, vmax=high)


def _summary_value(record: RunRecord, block: str, key: str) -> str:
    try:
        return f"{float(record.summary[block][key]):.3f} m"
    except (KeyError, TypeError, ValueError):
        return "n/a"


def _cell_edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges for pcolormesh from (possibly uneven) cell centres."""
    if centres.size == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    middle = 0.5 * (centres[1:] + centres[:-1])
    return np.concatenate(
        [[2 * centres[0] - middle[0]], middle, [2 * centres[-1] - middle[-1]]]
    )


#: Bytes of a series read at once by max_over_frames.
READ_BLOCK_BYTES = 32 << 20


def max_over_frames(series) -> float:
    """nanmax of a (T, ...) series read a block of frames at a time, READ_BLOCK_BYTES at
    most (it may be a streamed dataset, too large for memory; one read a frame cost 40 ms
    of the seed run's end,
    docs/benchmarks.md, "Why the product path is as it is: plots: two processes, maps drawn ahead").
    Frames without a finite value
    are left out; NaN if every frame is."""
    frame_bytes = max(1, int(np.prod(series.shape[1:], dtype=np.int64)) * series.dtype.itemsize)
    step = max(1, READ_BLOCK_BYTES // frame_bytes)
    top = -math.inf
    for t in range(0, len(series), step):
        block = np.asarray(series[t:t + step])
        counted = np.isfinite(block).reshape(len(block), -1).any(axis=1)  # frames with a value
        if counted.any():
            top = max(top, float(np.nanmax(block[counted])))
    return top if top > -math.inf else math.nan


@dataclass(frozen=True, eq=False)
class VelocityMapInputs:
    """Everything one velocity map is drawn from: maps of equal `digest` are the same PNG
    (runout.plot_drafts draws them ahead from the frames as they come)."""

    component: str  # "vy" or "vz"
    peak: dict  # value_m_s, time_s, y_m, z_m
    time_s: float  # of the frame drawn: the output time closest to the peak's
    y_m: np.ndarray
    z_m: np.ndarray
    values_m_s: np.ndarray  # (Nz, Ny) the component at that frame
    density_kg_m3: np.ndarray  # (Nz, Ny) at that frame
    threshold_kg_m3: float  # MIN_DENSITY_FRACTION x the largest density of the series
    seed_line: str | None  # the seed paper's value underneath, or None

    def digest(self) -> str:
        scalars = (self.component, sorted((k, float(v)) for k, v in self.peak.items()), float(self.time_s),
                   float(self.threshold_kg_m3), self.seed_line)
        h = hashlib.sha256(repr(scalars).encode())
        for a in (self.y_m, self.z_m, self.values_m_s, self.density_kg_m3):
            a = np.ascontiguousarray(a, dtype=np.float64)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        return h.hexdigest()


def velocity_map_inputs(fields: FieldSeries, peak: dict, component: str,
                        seed: SeedCase | None = None, threshold_kg_m3: float | None = None) -> VelocityMapInputs:
    """What the velocity map of `component` at its peak reads of a whole field series
    (`threshold_kg_m3`: the mask's, if the caller has it: a pass over every frame)."""
    frame = int(np.argmin(np.abs(fields.times_s - peak["time_s"])))
    series = fields.vy_m_s if component == "vy" else fields.vz_m_s
    return VelocityMapInputs(
        component, dict(peak), float(fields.times_s[frame]), np.asarray(fields.y_m),
        np.asarray(fields.z_m), np.asarray(series[frame]), np.asarray(fields.density_kg_m3[frame]),
        map_threshold_kg_m3(fields) if threshold_kg_m3 is None else threshold_kg_m3,
        seed.peak_line(component) if seed is not None else None)


def map_threshold_kg_m3(fields: FieldSeries) -> float:
    """The velocity maps' density mask: MIN_DENSITY_FRACTION x the series' largest density."""
    return MIN_DENSITY_FRACTION * max_over_frames(fields.density_kg_m3)


def _velocity_map(
    fields: FieldSeries, peak: dict, component: str, path: str | os.PathLike,
    seed: SeedCase | None = None, threshold_kg_m3: float | None = None,
) -> Path:
    """One coarse-grained velocity map at the output time closest to the peak's time."""
    return _save(velocity_map_figure(velocity_map_inputs(fields, peak, component, seed, threshold_kg_m3)),
                 path)


def velocity_figure(fields: FieldSeries, peak: dict, component: str,
                    seed: SeedCase | None = None) -> Figure:
    """The figure of one velocity map, not yet rendered; with the seed paper's Table 2
    value of that component underneath when `seed` is given."""
    return velocity_map_figure(velocity_map_inputs(fields, peak, component, seed))


def velocity_map_figure(inputs: VelocityMapInputs) -> Figure:
    """The figure of one velocity map from its inputs, not yet rendered."""
    component, peak, threshold = inputs.component, inputs.peak, inputs.threshold_kg_m3
    y_m, z_m, density = inputs.y_m, inputs.z_m, inputs.density_kg_m3
    negligible = ~(density >= threshold)
    values = np.ma.masked_array(inputs.values_m_s, mask=negligible | ~np.isfinite(inputs.values_m_s))
    symbol = "$v_y$" if component == "vy" else "$v_z$"
    if component == "vz":  # diverging, centred on zero: up and down read at a glance
        limit = float(np.ma.max(np.ma.abs(values))) if values.count() else 1.0
        cmap, norm = "RdBu_r", Normalize(vmin=-limit, vmax=limit)
    else:
        cmap = "viridis"
        norm = Normalize(float(values.min()), float(values.max())) if values.count() else None
    cmap = matplotlib.colormaps[cmap].with_extremes(bad="white")

    occupied_y = y_m[np.any(~negligible, axis=0)]
    occupied_z = z_m[np.any(~negligible, axis=1)]
    y_edges, z_edges = _cell_edges(y_m), _cell_edges(z_m)
    y_max = min(1.1 * occupied_y.max(), y_edges[-1]) if occupied_y.size else y_edges[-1]
    z_max = min(1.2 * occupied_z.max(), z_edges[-1]) if occupied_z.size else z_edges[-1]
    fig, ax = _geometry_figure(y_max, z_max)
    mesh = ax.pcolormesh(y_edges, z_edges, values, cmap=cmap, norm=norm, shading="flat")
    # outline of the material, since near-zero velocities are nearly white too
    if y_m.size > 1 and z_m.size > 1 and 0 < values.count() < values.size:
        ax.contour(y_m, z_m, density, levels=[threshold],
                   colors="0.35", linewidths=0.8)
    (marker,) = ax.plot(
        peak["y_m"], peak["z_m"], marker="*", ms=16, mfc="gold", mec="black", ls="none",
        label=f"peak {symbol} = {peak['value_m_s']:.3f} m/s at "
              f"(y, z) = ({peak['y_m']:.3f}, {peak['z_m']:.3f}) m",
    )
    outline = Line2D([], [], color="0.35", lw=0.8,
                     label=f"density = {MIN_DENSITY_FRACTION:.0%} of max (white: below)")
    ax.set_xlim(max(0.0, y_edges[0]), y_max)
    ax.set_ylim(max(0.0, z_edges[0]), z_max)
    ax.set_facecolor("white")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"Coarse-grained {symbol} at t = {inputs.time_s:.3f} s "
                 f"(time of peak {symbol})")
    ax.legend(handles=[marker, outline], loc="upper center", bbox_to_anchor=(0.5, -0.16), ncols=2,
              fontsize="small", frameon=False)
    _colorbar(fig, ax, mesh, f"{symbol} [m/s]")
    if inputs.seed_line is not None:
        ax.annotate(inputs.seed_line, xy=(0.5, 0.0), xycoords="axes fraction",
                    xytext=(0, -58), textcoords="offset points", ha="center", va="top",
                    fontsize="small", color="0.3", annotation_clip=False)
    return fig


def plot_velocity_maps(
    record: RunRecord, peaks: dict, path_vy: str | os.PathLike, path_vz: str | os.PathLike
) -> list[Path]:
    """v_y at the time of peak v_y and v_z at the time of peak v_z (seed Figs. 5-6).

    `peaks` is the peak table (`{"vy": {value_m_s, time_s, y_m, z_m}, "vz": {...}}`);
    a component whose peak is missing or undefined (null/NaN) is skipped.
    """
    if record.fields is None:
        raise ValueError("record has no fields")
    return [task.draw() for task in _velocity_map_tasks(record, peaks, Path(path_vy), Path(path_vz))]


class PlotTask(NamedTuple):
    """One plot to write: `draw()` writes it to `path`. `ahead`: drawn ahead (record.drafts),
    only written here. `reads_frames`: drawing reads the streamed frames of the
    still-open frames file (a map drawn from the record's fields at the end)."""

    path: Path
    draw: Callable[[], object]
    ahead: bool = False
    reads_frames: bool = False


def _velocity_map_tasks(record: RunRecord, peaks: dict | None, path_vy: Path, path_vz: Path):
    """A PlotTask for each velocity map with a defined peak, v_y first; a map drawn ahead
    from the same inputs (record.drafts) is only written."""
    tasks = []
    paths = {"vy": path_vy, "vz": path_vz}
    components = [(c, paths[c]) for c in _mapped_components(peaks)]
    threshold = map_threshold_kg_m3(record.fields) if components else None  # once for both maps
    for component, path in components:
        if record.drafts is None:
            tasks.append(PlotTask(path, lambda c=component, path=path: _velocity_map(
                record.fields, peaks[c], c, path, _seed_of(record), threshold), False,
                record.frames is not None))
            continue
        inputs = velocity_map_inputs(record.fields, peaks[component], component, _seed_of(record), threshold)
        drawn = record.drafts.png_for(inputs)
        if drawn is not None:
            tasks.append(PlotTask(path, lambda path=path, drawn=drawn: atomic_write_bytes(path, drawn), True))
        else:  # drawn from the inputs read for the comparison, not read again
            tasks.append(PlotTask(path, lambda path=path, inputs=inputs: _save(velocity_map_figure(inputs), path)))
    return tasks


def _mapped_components(peaks: dict | None) -> list[str]:
    """The components with a velocity map to draw: those with a defined peak, v_y first."""
    return [c for c in ("vy", "vz") if _peak_defined(peaks, c)]


def _peak_defined(peaks: dict | None, component: str) -> bool:
    peak = (peaks or {}).get(component)
    if not isinstance(peak, dict):
        return False
    keys = ("value_m_s", "time_s", "y_m", "z_m")
    return all(
        isinstance(peak.get(k), numbers.Real) and not isinstance(peak[k], bool)
        and math.isfinite(peak[k])
        for k in keys
    )


def _series_tasks(record: RunRecord, out_dir: str | os.PathLike) -> list[PlotTask]:
    """The run-out plot always, the profiles' when present: drawn from the record's series
    in memory, never ahead (the plots a record allows: these, then _map_tasks')."""
    out = Path(out_dir) / PLOTS_DIR
    tasks = [PlotTask(out / "runout.png", lambda: plot_runout(record, out / "runout.png"))]
    if record.profiles is not None:
        tasks.append(PlotTask(out / "profiles.png", lambda: plot_profiles(record, out / "profiles.png")))
    return tasks


def _map_tasks(record: RunRecord, out_dir: str | os.PathLike) -> list[PlotTask]:
    """The velocity maps' PlotTasks, when fields are present and a defined peak table is
    known (`record.peaks`, else `summary["peaks"]`); they read the stored field series (its
    densities, for the mask's scale, and the peaks' frames)."""
    if record.fields is None:
        return []
    out = Path(out_dir) / PLOTS_DIR
    return _velocity_map_tasks(record, _peaks(record), out / "velocity_vy.png", out / "velocity_vz.png")


def _peaks(record: RunRecord) -> dict | None:
    return record.peaks if record.peaks is not None else record.summary.get("peaks")


def _maps_drafted(record: RunRecord) -> bool:
    """Whether every velocity map to draw was drawn ahead (record.drafts), as far as can be
    told without reading the field series."""
    if record.fields is None or record.drafts is None:
        return False
    components = _mapped_components(_peaks(record))
    return bool(components) and all(record.drafts.drafted(c) for c in components)


def write_plots(record: RunRecord, out_dir: str | os.PathLike, processes: int = 1,
                meanwhile: Callable[[], object] | None = None,
                after_frames: Callable[[], object] | None = None) -> list[str]:
    """Write the plots the record's outputs allow (_series_tasks, _map_tasks); return their
    paths relative to out_dir.

    processes > 1 (a command-line run with a free core): a forked child draws the later
    half of the plots still to draw (the velocity maps, or the profiles when the maps were
    drawn ahead) while this process draws the first half from memory, writes the maps drawn
    ahead and then runs `meanwhile` (write_all: the ParaView files), about halving the wall
    time of both
    (docs/benchmarks.md, "Why the product path is as it is: plots: two processes, maps drawn ahead").
    Where every map was drawn
    ahead (record.drafts), the profiles' child is forked before the maps' inputs are read to
    be compared with the drafts (a pass over the stored densities), and maps found stale
    after all are split the same way, with a second child. Both processes may read the
    streamed frames of the still-open HDF5 file at once: HDF5 reads with pread, so the
    descriptor they share has no offset to race on, and neither writes to it. A child that
    fails leaves its plots to this process, which draws them again, so the files are those
    of a serial write either way. `meanwhile` runs once in any case, after this process's
    plots. `after_frames` (write_all: result.h5, which completes and closes the frames
    file) runs once no plot still to draw reads the streamed frames: also while a child
    draws, when none of the children's plots reads them (their map drafts were current).
    """
    out = Path(out_dir)
    parallel = processes > 1 and hasattr(os, "fork")
    children: list[tuple[int, list[PlotTask]]] = []  # (pid, the plots it draws)

    def fork_later_half(todo: list[PlotTask]) -> list[PlotTask]:
        if not parallel or len(todo) < 2:
            return todo
        mine, theirs = todo[:len(todo) // 2], todo[len(todo) // 2:]
        children.append((_draw_in_child(theirs), theirs))
        return mine

    series = _series_tasks(record, out)
    mine: list[PlotTask] = []
    try:
        if _maps_drafted(record):  # the maps are most likely written as drawn: profiles' child first
            mine = fork_later_half(series)
            maps = _map_tasks(record, out)
            mine += fork_later_half([task for task in maps if not task.ahead])
        else:
            maps = _map_tasks(record, out)
            mine = fork_later_half(series + [task for task in maps if not task.ahead])
        tasks = series + maps
        for task in mine + [task for task in maps if task.ahead]:
            task.draw()  # the series' plots first, then the maps drawn ahead
        if meanwhile is not None:
            meanwhile()
        if after_frames is not None and not any(task.reads_frames for _, theirs in children
                                                for task in theirs):
            after_frames()
            after_frames = None
    finally:  # a failure here still waits for the children: no plot is written after it
        statuses = [os.waitpid(pid, 0)[1] for pid, _ in children]
    for status, (_, theirs) in zip(statuses, children):
        if status != 0 or not all(task.path.is_file() for task in theirs):
            for task in theirs:
                task.draw()
    if after_frames is not None:
        after_frames()
    return [task.path.relative_to(out).as_posix() for task in tasks]


def _draw_in_child(tasks) -> int:
    """Fork a child that draws `tasks` and exits at once: its pid (run_in_child)."""
    return run_in_child(lambda: [task.draw() for task in tasks])


def run_in_child(work: Callable[[], object]) -> int:
    """Fork a child that runs `work` and exits at once, with status 0 if `work` returned
    (no interpreter teardown, no handler of the parent's, no flush of its open HDF5
    files): its pid. Also runout.plot_drafts' drawing children."""
    with _FORK_LOCK:  # not while another thread draws (warm_up)
        pid = os.fork()
    if pid == 0:
        status = 1
        try:
            work()
            status = 0
        finally:
            os._exit(status)
    return pid
