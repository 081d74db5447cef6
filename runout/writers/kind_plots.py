"""PNG plots of a bench-test scene's run (issue 27), one a kind, always written with its
files as the column's plots are (runout.writers.plots: Figure and the Agg canvas, never
pyplot; the same rendering, atomic writes):

- `heap_profile.png` (cylinder_lift): the heap's radial profile h(r) (the top of the
  highest grain per annulus, the `heap.profile` of result.json) over the grains' tops
  pooled around the axis, the band of heights the angle was fitted in (`angle_window_m`),
  and the flank at the fitted angle, placed through the profile's points in that band (the
  fit itself is a mean over 8 azimuthal sectors: its slope is the angle, its height here
  the profile's); the settled column and the run-out radius for scale. True scale, so the
  angle drawn is the angle.
- `discharge_curve.png` (hopper_discharge): the discharged mass M(t), the steady window
  and the least-squares line of the fitted rate through it (the same line: slope
  `mass_flow_kg_s`, through the window's samples), Beverloo's rate beside it, the fill's
  mass and the time to empty.
- `plane_flows.png` (equipment): the net mass through each measuring plane over time with
  its fitted steady rate (the line through its 20%-80% window, as the discharge curve's),
  and the mass still in the equipment.
- `drum_snapshot.png` (rotating_drum): the grains at the end seen along the drum's axis
  (an x-z view of every grain, the depth y pooled, the nearest in front), true size,
  coloured by speed |v|, the drum's shell, and the free surface fitted to this snapshot
  (engine.observables.drum.free_surface_angle, as at every sample) with its fit window.

Only what result.json's block holds and the grains' final state are read: no per-grain
array goes into result.json.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from api_schemas.result_kinds import KIND_BLOCKS

from .plots import PLOTS_DIR, _colorbar, _save

PLOT_NAMES = {"cylinder_lift": "heap_profile", "hopper_discharge": "discharge_curve",
              "rotating_drum": "drum_snapshot", "equipment": "plane_flows"}



def write_kind_plots(out_dir: str | os.PathLike, summary: dict, sim) -> list[str]:
    """The kind's plot from its result block and the grains' final state (`sim`, the
    engine's simulation at the end); paths relative to out_dir."""
    kind = summary["scene_kind"]
    block = summary[KIND_BLOCKS[kind]]
    active = ~np.asarray(sim.parked, dtype=bool)
    grains = (np.asarray(sim.pos)[active], np.asarray(sim.vel)[active], np.asarray(sim.rad)[active])
    figure = {"cylinder_lift": heap_figure, "hopper_discharge": lambda b, _: discharge_figure(b),
              "rotating_drum": drum_figure, "equipment": lambda b, _: equipment_figure(b)}[kind](block, grains)
    relative = f"{PLOTS_DIR}/{PLOT_NAMES[kind]}.png"
    _save(figure, Path(out_dir) / relative)
    return [relative]


def flank_line(block: dict) -> tuple[float, float, np.ndarray] | None:
    """The heap's flank as drawn: (intercept a, slope -tan(theta), the profile's r in the fit
    band) of h = a - r tan(theta), a by least squares through the profile points whose
    height lies in `angle_window_m`; None without a fitted angle or such points."""
    angle, window = block.get("angle_of_repose_deg"), block.get("angle_window_m")
    r = np.asarray(block["profile"]["r_m"], dtype=float)
    h = np.asarray(block["profile"]["h_m"], dtype=float)
    if angle is None or not window or r.size == 0:
        return None
    inside = (h >= window[0]) & (h <= window[1])
    if not inside.any():
        return None
    slope = -math.tan(math.radians(angle))
    return float(np.mean(h[inside] - slope * r[inside])), slope, r[inside]


def heap_figure(block: dict, grains) -> Figure:
    from engine.scenes.cylinder_lift import CENTRE

    pos, _, rad = grains
    fig = Figure(figsize=(9.0, 4.8))
    ax = fig.add_subplot()
    r_grain = np.hypot(pos[:, 0] - CENTRE[0], pos[:, 1] - CENTRE[1])
    ax.scatter(r_grain, pos[:, 2] + rad, s=4, color="0.75", lw=0, label="grain tops (all azimuths)")
    profile = block["profile"]
    ax.plot(profile["r_m"], profile["h_m"], color="C0", lw=1.6, marker="o", ms=3,
            label=f"profile h(r), annuli of {profile['bin_width_m']:.3g} m")
    r0, h0 = block["cylinder_radius_m"], block["initial_height_m"]
    ax.add_patch(Rectangle((0.0, 0.0), r0, h0, fill=False, ec="0.45", ls="--", lw=1.0,
                           label=f"settled column (R0 = {r0:.3g} m, H0 = {h0:.3g} m)"))
    window = block.get("angle_window_m")
    if window:
        ax.axhspan(window[0], window[1], color="C2", alpha=0.10, lw=0, label="heights of the angle's fit")
    line = flank_line(block)
    if line is not None:
        a, slope, r_fit = line
        span = np.array([r_fit.min(), r_fit.max()])
        pad = 0.25 * max(span[1] - span[0], profile["bin_width_m"])
        r_line = np.array([max(span[0] - pad, 0.0), span[1] + pad])
        sigma = block.get("angle_of_repose_sigma_deg")
        ax.plot(r_line, a + slope * r_line, color="C3", lw=2.0,
                label=f"flank at the fitted angle {block['angle_of_repose_deg']:.1f}"
                + (f" ± {sigma:.1f}" if sigma is not None else "") + " deg")
    ax.axvline(block["runout_radius_m"], color="C1", lw=1.0, ls=":",
               label=f"run-out radius {block['runout_radius_m']:.3g} m "
                     f"({block['mass_fraction']:.0%} of the mass)")
    ax.set_aspect("equal")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0, top=1.15 * max(h0, block["final_height_m"]))
    ax.set_xlabel("distance from the tube's axis r [m]")
    ax.set_ylabel("height z [m]")
    angle = block.get("angle_of_repose_deg")
    ax.set_title("Heap at rest: " + (f"angle of repose {angle:.1f} deg" if angle is not None
                                      else "angle of repose not fitted (too few sectors with a flank)"))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return fig


def steady_line(block: dict, time_s=None, mass_kg=None) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, M) of the fitted rate's line over the steady window: slope mass_flow_kg_s, through
    the window's samples by least squares (the fit's own line); None without a fit. The
    series are the block's (time_s, discharged_kg) unless given (a plane's)."""
    rate, window = block.get("mass_flow_kg_s"), block.get("steady_window_s")
    if rate is None or not window:
        return None
    t = np.asarray(block["time_s"] if time_s is None else time_s, dtype=float)
    m = np.asarray(block["discharged_kg"] if mass_kg is None else mass_kg, dtype=float)
    inside = (t >= window[0]) & (t <= window[1])
    if not inside.any():
        return None
    intercept = float(np.mean(m[inside]) - rate * np.mean(t[inside]))
    ends = np.array(window, dtype=float)
    return ends, intercept + rate * ends


def discharge_figure(block: dict) -> Figure:
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    t = np.asarray(block["time_s"], dtype=float)
    m = np.asarray(block["discharged_kg"], dtype=float)
    ax.plot(t, m, color="C0", lw=2.0, label="discharged mass M(t)")
    window = block.get("steady_window_s")
    if window:
        ax.axvspan(window[0], window[1], color="C2", alpha=0.12, lw=0,
                   label=f"steady window {window[0]:.3g}-{window[1]:.3g} s (20%-80% of what left)")
    line = steady_line(block)
    if line is not None:
        sigma = block.get("mass_flow_sigma_kg_s")
        ax.plot(*line, color="C3", lw=2.0, ls="--",
                label=f"fitted W = {block['mass_flow_kg_s']:.4g}" + (f" ± {sigma:.2g}" if sigma is not None else "")
                + " kg/s")
        beverloo = (block.get("beverloo") or {}).get("mass_flow_kg_s")
        if beverloo is not None:
            t_mid, m_mid = float(np.mean(line[0])), float(np.mean(line[1]))
            ends = np.asarray(line[0])
            ax.plot(ends, m_mid + beverloo * (ends - t_mid), color="0.4", lw=1.2, ls=":",
                    label=f"Beverloo W = {beverloo:.4g} kg/s (a reference, not a fit)")
    if block.get("fill_mass_kg"):
        ax.axhline(block["fill_mass_kg"], color="0.5", lw=0.8, ls="-.", label=f"fill {block['fill_mass_kg']:.4g} kg")
    if block.get("time_to_empty_s") is not None:
        ax.axvline(block["time_to_empty_s"], color="C1", lw=1.0, ls=":",
                   label=f"time to empty {block['time_to_empty_s']:.3g} s")
    ax.set_xlabel("time since the outlet opened t [s]")
    ax.set_ylabel("discharged mass [kg]")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    rate = block.get("mass_flow_kg_s")
    ax.set_title("Silo discharge: " + (f"W = {rate:.4g} kg/s" if rate is not None else "no steady rate fitted"))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    return fig


def drum_surface(block: dict, grains):
    """The free surface fitted to the final snapshot (None where it cannot be)."""
    from engine.observables import drum as drum_obs

    pos, vel, rad = grains
    radius = 0.5 * block["diameter_m"]
    try:  # as engine/scenes/rotating_drum.py fits it at every sample (the centre at (0, R))
        return drum_obs.free_surface_angle(pos, rad, (0.0, radius), radius, velocity_m_s=vel, max_speed_m_s=None)
    except ValueError:
        return None


def drum_figure(block: dict, grains) -> Figure:
    pos, vel, rad = grains
    radius = 0.5 * block["diameter_m"]
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    speed = np.linalg.norm(vel, axis=1)
    order = np.argsort(-pos[:, 1])  # the nearest (smallest y) drawn last, in front
    norm = Normalize(0.0, float(speed.max()) if speed.size and speed.max() > 0.0 else 1.0)
    discs = EllipseCollection(2.0 * rad[order], 2.0 * rad[order], np.zeros(order.size), units="xy",
                              offsets=np.column_stack([pos[order, 0], pos[order, 2]]),
                              offset_transform=ax.transData, cmap="viridis", norm=norm,
                              edgecolors="0.2", linewidths=0.2)
    discs.set_array(speed[order])
    ax.add_collection(discs)
    _colorbar(fig, ax, discs, "speed |v| [m/s]")
    ax.add_patch(Circle((0.0, radius), radius, fill=False, ec="0.2", lw=1.4))
    surface = drum_surface(block, grains)
    if surface is not None:
        theta = math.radians(surface.signed_angle_deg)
        along, normal = np.array([math.cos(theta), math.sin(theta)]), np.array([-math.sin(theta), math.cos(theta)])

        def points(s):
            s = np.asarray(s, dtype=float)[:, None]
            return np.array([0.0, radius]) + s * along + surface.offset_m * normal

        chord = points([-0.5 * surface.chord_m, 0.5 * surface.chord_m])
        fit = points(surface.window_s_m)
        ax.plot(chord[:, 0], chord[:, 1], color="C3", lw=1.0, ls="--")
        ax.plot(fit[:, 0], fit[:, 1], color="C3", lw=2.4,
                label=f"free surface at the end: {surface.angle_deg:.1f} deg (solid: the part fitted)")
    else:
        ax.plot([], [], " ", label="free surface not fitted at the end (too few surface grains)")
    mean = block.get("dynamic_angle_deg")
    if mean is not None:
        sigma = block.get("dynamic_angle_sigma_deg")
        ax.plot([], [], " ", label=f"steady-window mean {mean:.1f}" + (f" ± {sigma:.1f}" if sigma is not None else "")
                + " deg")
    ax.set_xlim(-1.08 * radius, 1.08 * radius)
    ax.set_ylim(-0.08 * radius, 2.08 * radius)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"Drum at the end (seen along its axis), {block['speed_rpm']:.3g} rpm, Fr = {block['froude_number']:.3g}")
    ax.legend(loc="upper left", fontsize="small")
    return fig


def equipment_figure(block: dict) -> Figure:
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    t = np.asarray(block["time_s"], dtype=float)
    for k, plane in enumerate(block["planes"]):
        series = np.asarray(plane["net_mass_series_kg"], dtype=float)
        ax.plot(t, series, color=f"C{k % 10}", lw=2.0, label=f"through {plane['name']}")
        line = steady_line(plane, t, series)
        if line is not None:
            ax.plot(*line, color=f"C{k % 10}", lw=1.2, ls="--",
                    label=f"{plane['name']}: W = {plane['mass_flow_kg_s']:.4g} kg/s")
    ax.plot(t, block["in_equipment_series_kg"], color="0.4", lw=1.2, ls="-.", label="in the equipment")
    ax.set_xlabel("time since the release t [s]")
    ax.set_ylabel("mass [kg]")
    ax.set_xlim(left=0.0)
    ax.set_title("Mass through the measuring planes" if block["planes"] else "Mass in the equipment")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig
