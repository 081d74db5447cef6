"""A sweep's charts (issue 12, section 1): each observable against the swept parameter.

`<observable>.png` (runout_m, front_m, peak_vy_m_s, peak_vz_m_s): the seed mean at every
point with an error bar of one seed spread (the sample standard deviation of one run), the
first parameter along x, one line per value of the second. An aspect-ratio axis is drawn
at the measured a of each point (its own spread as a horizontal bar), not at the target.
An aspect-ratio sweep also gets `normalised_runout.png`: (L - L0)/L0 against a, log-log,
with the fitted lambda a^alpha and the quasi-2D channel law of Lube et al. (2005).

A bench-test kind's sweep (sweep.json's `scene_kind` set) charts its `headline` observable
(`<headline>.png`: angle_of_repose_deg of a heap, mass_flow_kg_s of a silo, dynamic_angle_deg
of a drum; runout.sweep.HEADLINES, else the block's first numeric field, else no chart) the
same way; a cylinder-lift aspect-ratio sweep also gets `normalised_runout.png`:
(R_inf - R0)/R0 against the measured a = H0 / R0 with the fit and Lube et al. (2004), and
the heap's edge (R_edge - R0)/R0 with its own fit, the extent the law measures.
Built on `matplotlib.figure.Figure` with the Agg canvas, never pyplot (see plots.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FormatStrFormatter

from api_schemas.sweep import ASPECT_RATIO
from runout.sweep import NORMALISED_EDGE, NORMALISED_RUNOUT, OBSERVABLES, UNIT_SUFFIXES, lube_2005
from runout.writers.atomic import atomic_write
from runout.writers.plots import DPI

CHARTS = {"runout_m": "run-out L [m]", "front_m": "front of the connected mass [m]",
          "toe_m": "toe of the deposit [m]", "peak_vy_m_s": "peak $v_y$ [m/s]", "peak_vz_m_s": "peak $v_z$ [m/s]"}
NORMALISED = "normalised_runout"


def _lines(result: dict) -> list[tuple[str, list[dict]]]:
    """(label, points) per value of the second parameter (one unlabelled line in 1-D)."""
    axes = result["parameters"]
    if len(axes) == 1:
        return [("", result["points"])]
    other = axes[1]["path"]
    return [(f"{other} = {v:g}", [p for p in result["points"] if p["values"][other] == v])
            for v in axes[1]["values"]]


def _x(points: list[dict], path: str) -> tuple[np.ndarray, np.ndarray | None]:
    if path == ASPECT_RATIO:
        if points and "observables" in points[0]:  # a cylinder lift's measured H0 / R0 (else the target)
            a = [p["observables"].get("aspect_ratio") or {"mean": p["values"][path], "seed_spread": None}
                 for p in points]
            spread = [v["seed_spread"] for v in a]
            return np.array([v["mean"] for v in a], dtype=float), None if None in spread else np.array(spread)
        spread = [p["aspect_ratio_seed_spread"] for p in points]
        return (np.array([p["aspect_ratio"] for p in points]),
                None if None in spread else np.array(spread))
    return np.array([p["values"][path] for p in points]), None


def _label(name: str) -> str:
    """`angle_of_repose_deg` -> "angle of repose [deg]" (the unit from the name's suffix)."""
    suffix, unit = next(((s, u) for s, u in UNIT_SUFFIXES if name.endswith(s)), ("", ""))
    return name[:len(name) - len(suffix)].replace("_", " ") + (f" [{unit}]" if unit else "")


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    return atomic_write(path, lambda temp: fig.savefig(temp, dpi=DPI, format="png"))


def write_observable_chart(path: Path, result: dict, key: str) -> Path | None:
    """One observable's chart; None (nothing written) when no point has it."""
    if all(p.get(key) is None for p in result["points"]):  # a sweep.json from before the toe has none
        return None
    spread_key = OBSERVABLES[key][0]
    x_path = result["parameters"][0]["path"]
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.add_subplot()
    for label, points in _lines(result):
        points = [p for p in points if p[key] is not None]
        x, xerr = _x(points, x_path)
        yerr = [p[spread_key] or 0.0 for p in points]
        ax.errorbar(x, [p[key] for p in points], yerr=yerr, xerr=xerr, marker="o", capsize=3,
                    label=label or None)
    ax.set_xlabel("aspect ratio a = H / L0 (measured)" if x_path == ASPECT_RATIO else x_path)
    ax.set_ylabel(CHARTS[key])
    seeds = len(result["seeds"])
    ax.set_title(f"{CHARTS[key].split(' [')[0]}: mean of {seeds} seed(s), bars one seed spread", fontsize=10)
    if len(result["parameters"]) > 1:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def write_kind_chart(path: Path, result: dict, key: str) -> Path | None:
    """A bench-test kind's observable against the parameter (seed mean, bars one seed
    spread); None (nothing written) when no point has it."""
    if all(p["observables"].get(key, {}).get("mean") is None for p in result["points"]):
        return None
    x_path = result["parameters"][0]["path"]
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.add_subplot()
    for label, points in _lines(result):
        points = [p for p in points if p["observables"].get(key, {}).get("mean") is not None]
        x, xerr = _x(points, x_path)
        values = [p["observables"][key] for p in points]
        ax.errorbar(x, [v["mean"] for v in values], yerr=[v["seed_spread"] or 0.0 for v in values], xerr=xerr,
                    marker="o", capsize=3, label=label or None)
    ax.set_xlabel("aspect ratio a = H0 / R0 (measured)" if x_path == ASPECT_RATIO else x_path)
    ax.set_ylabel(_label(key))
    ax.set_title(f"{result['scene_kind']}: {key}, mean of {len(result['seeds'])} seed(s), bars one seed spread",
                 fontsize=10)
    if len(result["parameters"]) > 1:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _extent_points(ax, line: list[dict], read, label: str) -> None:
    """The deposit's extent as the experiments measure it (the channel's toe, a heap's edge):
    `read(point)` gives its {"mean", "seed_spread"}; points without it are left out."""
    points = [p for p in line if read(p).get("mean") is not None]
    if points:
        x, xerr = _x(points, ASPECT_RATIO)
        ax.errorbar(x, [read(p)["mean"] for p in points], xerr=xerr,
                    yerr=[read(p)["seed_spread"] or 0.0 for p in points], marker="s", linestyle="none",
                    capsize=3, mfc="none", label=label.strip())


def write_normalised_runout_chart(path: Path, result: dict) -> Path:
    """(L - L0)/L0 against the measured a, the fit(s) and Lube et al. (2005), log-log;
    a cylinder lift's (R_inf - R0)/R0 with Lube et al. (2004)."""
    lift = result.get("scene_kind") == "cylinder_lift"
    fig = Figure(figsize=(6.4, 4.6))
    ax = fig.add_subplot()
    points = result["points"]
    a, _ = _x(points, ASPECT_RATIO)
    a = a[np.isfinite(a)] if a.size else np.array([1.0])
    grid = np.geomspace(min(a.min(), 0.5) * 0.9, max(a.max(), 4.0) * 1.1, 200)
    for label, line in _lines(result):
        if lift:
            line = [p for p in line if p["observables"]["aspect_ratio"]["mean"] is not None
                    and p["observables"][NORMALISED_RUNOUT]["mean"] is not None]
            y = [p["observables"][NORMALISED_RUNOUT]["mean"] for p in line]
            yerr = [p["observables"][NORMALISED_RUNOUT]["seed_spread"] or 0.0 for p in line]
            x, xerr = _x(line, ASPECT_RATIO)
            _extent_points(ax, line, lambda p: p["observables"].get(NORMALISED_EDGE) or {}, f"edge {label}")
        else:
            y = [p["normalised_runout"] for p in line]
            yerr = [p["normalised_runout_seed_spread"] or 0.0 for p in line]
            x, xerr = _x(line, ASPECT_RATIO)
            _extent_points(ax, line, lambda p: {"mean": p.get("normalised_toe_runout"),
                                                "seed_spread": p.get("normalised_toe_runout_seed_spread")},
                           f"toe {label}")
        ax.errorbar(x, y, xerr=xerr, yerr=yerr, marker="o", linestyle="none", capsize=3,
                    label=(f"runout {label}" if lift else f"L at 95 % of the mass {label}").strip())
    for fit in result.get("toe_fits", []):
        at = ", ".join(f"{k} = {v:g}" for k, v in fit["at"].items())
        ax.plot(grid, fit["lambda"] * grid ** fit["alpha"], ":",
                label=f"{'edge' if lift else 'toe'} fit {at}: λ = {fit['lambda']:.3g}, α = {fit['alpha']:.3g}".replace(" :", ":"))
    for fit in result["fits"]:
        at = ", ".join(f"{k} = {v:g}" for k, v in fit["at"].items())
        se = ("" if fit["lambda_standard_error"] is None else
              f" ± {fit['lambda_standard_error']:.2g}")
        se_a = "" if fit["alpha_standard_error"] is None else f" ± {fit['alpha_standard_error']:.2g}"
        ax.plot(grid, fit["lambda"] * grid ** fit["alpha"], "-",
                label=f"fit {at}: λ = {fit['lambda']:.3g}{se}, α = {fit['alpha']:.3g}{se_a}".replace(" :", ":"))
    if lift:
        from engine.verification.correlations import lube_runout_ratio

        ax.plot(grid, lube_runout_ratio(grid), "k--", label="Lube et al. 2004: 1.24 a (a < 1.7), 1.6 a$^{1/2}$")
    else:
        law = np.array([lube_2005(v) for v in grid])
        ax.plot(grid, law, "k--", label="Lube et al. 2005 (deposit extent): 1.2 a (a < 2.3), 1.9 a$^{2/3}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_xlabel("aspect ratio a = H0 / R0 (measured)" if lift else "aspect ratio a = H / L0 (measured)")
    ax.set_ylabel("normalised run-out (R_inf - R0) / R0" if lift else "normalised run-out (L - L0) / L0")
    ax.set_title(f"mean of {len(result['seeds'])} seed(s), bars one seed spread", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def write_sweep_plots(out_dir: Path, result: dict) -> list[str]:
    """Every chart of the sweep into out_dir; their file names."""
    names = []
    if result.get("scene_kind") is not None:  # a bench-test kind: its headline observable
        key = result.get("headline")
        if key is not None and write_kind_chart(Path(out_dir) / f"{key}.png", result, key) is not None:
            names.append(f"{key}.png")
        if result["scene_kind"] == "cylinder_lift" and any(p["path"] == ASPECT_RATIO for p in result["parameters"]):
            write_normalised_runout_chart(Path(out_dir) / f"{NORMALISED}.png", result)
            names.append(f"{NORMALISED}.png")
        return names
    for key in CHARTS:
        if write_observable_chart(Path(out_dir) / f"{key}.png", result, key) is not None:
            names.append(f"{key}.png")
    if any(p["path"] == ASPECT_RATIO for p in result["parameters"]):
        write_normalised_runout_chart(Path(out_dir) / f"{NORMALISED}.png", result)
        names.append(f"{NORMALISED}.png")
    return names
