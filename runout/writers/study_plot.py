"""work_precision.png: a study's error against wall time, log-log (issue 5).

One point per non-finest level (its error against the finest level), labelled with its
time step as a fraction of t_c, so a designer reads off how much accuracy each extra
second buys. With several seeds each point has a bar of one standard error of the
difference of the two means; a bar drawn down to a tenth of its point means the error is
not resolved from the seed noise (consistent with zero). Run-out [m] and peak velocities
[m/s] have different units, so they get one panel each. The shaded band is the seed
spread: errors inside it are hidden by the randomness of the packing, and refining dt
further buys nothing there. The finest level's
Richardson estimate of its remaining error, where the study has one, is an open marker.
Built on `matplotlib.figure.Figure` with the Agg canvas, never pyplot (see plots.py).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from runout.study import difference_standard_error, unit_of
from runout.writers.atomic import atomic_write
from runout.writers.plots import DPI

WALL_LABEL = "wall time per run, excluding kernel loading [s]"
# (value column, error column, spread column, legend label, marker, colour)
_RUNOUT = [("runout_m", "runout_error_m", "runout_seed_spread_m", "run-out L", "o", "C0")]
_PEAKS = [("peak_vy_m_s", "peak_vy_error_m_s", "peak_vy_seed_spread_m_s", "peak $v_y$", "s", "C1"),
          ("peak_vz_m_s", "peak_vz_error_m_s", "peak_vz_seed_spread_m_s", "peak $v_z$", "^", "C2")]


def level_label(fraction: float) -> str:
    """0.05 -> "t_c/20" (a fraction that is not 1/n is written as a product)."""
    inverse = 1.0 / fraction
    if abs(inverse - round(inverse)) < 1e-6 * inverse:
        return f"$t_c/{round(inverse)}$"
    return f"${fraction:g}\\,t_c$"


def _difference_noise(levels: list[dict], spread_key: str, fraction: float) -> float | None:
    """Standard error of (level mean - finest mean) from the two seed spreads."""
    level = next(lv for lv in levels if lv["dt_fraction_of_tc"] == fraction)
    return difference_standard_error(level.get(spread_key), levels[-1].get(spread_key),
                                     len(level["seeds"]))


def _panel(ax, result: dict, series, unit: str) -> bool:
    """Draw `series` on `ax`; False when nothing in it could be drawn on log axes."""
    levels = result["levels"]
    drawn = False
    for value_key, error_key, spread_key, label, marker, colour in series:
        if levels[-1].get(value_key) is None:
            continue
        points = [(lv["wall_time_s"], lv[error_key], lv["dt_fraction_of_tc"]) for lv in levels[:-1]
                  if lv[error_key] is not None and lv[error_key] > 0 and lv["wall_time_s"] > 0]
        if points:
            walls, errors, fractions = zip(*points)
            noise = [_difference_noise(levels, spread_key, fraction) for fraction in fractions]
            bars = None
            if all(n is not None for n in noise):  # a bar down to e/10: consistent with 0
                bars = [[min(n, 0.9 * e) for n, e in zip(noise, errors)], noise]
            ax.errorbar(walls, errors, yerr=bars, marker=marker, color=colour, capsize=3,
                        label=f"{label}: error against {level_label(levels[-1]['dt_fraction_of_tc'])}"
                        + (" (bars: 1 standard error from seed noise)" if bars else ""))
            for wall, error, fraction in points:
                ax.annotate(level_label(fraction), (wall, error), textcoords="offset points",
                            xytext=(5, 4), fontsize=8, color=colour)
            drawn = True
        estimate = (result.get("richardson") or {}).get(value_key) or {}
        remaining = estimate.get("remaining_error")
        if remaining and remaining > 0 and levels[-1]["wall_time_s"] > 0:
            ax.plot([levels[-1]["wall_time_s"]], [remaining], marker=marker, mfc="none", color=colour,
                    linestyle="none",
                    label=f"{label}: finest level {level_label(levels[-1]['dt_fraction_of_tc'])}, "
                    f"Richardson estimate (p = {estimate['observed_order']:.2g})")
            drawn = True
        spreads = [lv[spread_key] for lv in levels if lv.get(spread_key)]
        if spreads:
            ax.axhspan(min(spreads), max(spreads), color=colour, alpha=0.15, lw=0,
                       label=f"{label}: seed spread (sample std, range over levels)")
            drawn = True
    ax.set_xscale("log")
    ax.set_yscale("log")
    walls = [lv["wall_time_s"] for lv in levels if lv["wall_time_s"] > 0]
    if walls:  # at least a decade, so that a major tick is labelled
        centre, half = math.sqrt(min(walls) * max(walls)), max(math.sqrt(max(walls) / min(walls)) * 1.3, 3.2)
        ax.set_xlim(centre / half, centre * half)
        ax.xaxis.set_minor_formatter(NullFormatter())  # crowded on a short wall-time range
    ax.set_xlabel(WALL_LABEL)
    ax.set_ylabel(f"error [{unit}]")
    ax.grid(True, which="both", alpha=0.3)
    if drawn:
        ax.legend(fontsize=7, loc="best")
    else:
        ax.text(0.5, 0.5, "no non-zero error to draw", transform=ax.transAxes, ha="center")
    return drawn


def _kind_view(result: dict) -> tuple[dict, list, str]:
    """A scene kind's study as the column's table for _panel: its headline's value, error and
    spread as columns of each level."""
    name = result["headline"]
    levels = [{**{k: v for k, v in lv.items() if k != "observables"}, name: lv["observables"][name]["value"],
               f"{name}_error": lv["observables"][name]["error"],
               f"{name}_seed_spread": lv["observables"][name]["seed_spread"]} for lv in result["levels"]]
    series = [(name, f"{name}_error", f"{name}_seed_spread", name.replace("_", " "), "o", "C0")]
    return {**result, "levels": levels}, series, unit_of(name) or "1"


def write_work_precision_plot(path: str | os.PathLike, result: dict) -> Path:
    """Render the study.json tree `result` as work_precision.png at `path` (atomically); a
    scene kind's for its headline observable."""
    if "scene_kind" in result:
        fig = Figure(figsize=(6.0, 4.6))
        ax = fig.subplots()
        if result.get("headline") is None:
            ax.text(0.5, 0.5, "no observable every run reported", transform=ax.transAxes, ha="center")
        else:
            view, series, unit = _kind_view(result)
            _panel(ax, view, series, unit)
            ax.set_title(f"{result['scene_kind']}: {result['headline']}")
        return atomic_write(path, lambda p: fig.savefig(p, dpi=DPI, format="png"))
    has_peaks = result["levels"][-1].get("peak_vy_m_s") is not None
    fig = Figure(figsize=(11.0 if has_peaks else 6.0, 4.6))
    axes = fig.subplots(1, 2 if has_peaks else 1, squeeze=False)[0]
    _panel(axes[0], result, _RUNOUT, "m")
    axes[0].set_title("run-out (95% mass)")
    if has_peaks:
        _panel(axes[1], result, _PEAKS, "m/s")
        axes[1].set_title("peak velocities")
    seeds = len(result["levels"][0]["seeds"])
    fig.suptitle(f"Error against run time ({seeds} seed{'s' if seeds > 1 else ''} per level; "
                 f"dominant error: {result.get('dominant_error') or 'unknown (one seed)'})")
    fig.set_layout_engine("constrained")
    return atomic_write(path, lambda temp: fig.savefig(temp, dpi=DPI, format="png"))
