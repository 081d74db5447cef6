"""Design charts (issue 12, section 1): one scene over one or two parameters, several seeds.

`point_requests` turns a SweepRequest into one ordinary single-seed SimulationRequest per
(point, seed), measuring run-out and peaks only (`runout.study.measurement_body`, as a
study's levels do); `assemble_sweep` turns their result summaries into sweep.json: per
point the seed means of the measured column height and aspect ratio, run-out L, the
normalised run-out (L - L0)/L0, the front and the peaks, each with its seed spread (sample
standard deviation), and the cost. For an aspect-ratio sweep it fits

    (L - L0) / L0 = lambda a^alpha

to the points' seed means against their measured a (`fit_power_law`, scipy's curve_fit,
weighted by the seed standard errors) and sets it beside the channel experiments of
Lajeunesse et al. (2005): 1.2 a for a < 2.3, 1.9 a^(2/3) above (`lajeunesse_2005`).

Both are pure (no engine, no files): the service fans the point requests out as child
jobs and assembles the same sweep.json from their summaries (worker.jobdriver);
runout.sweep_runner runs them locally and writes the files.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from api_schemas.request import SimulationRequest
from api_schemas.sweep import ASPECT_RATIO, SweepRequest, SweepResult
from runout.study import _finite as finite
from runout.study import _spread as seed_spread
from runout.study import measurement_body

__all__ = ["SWEEP_JSON", "SWEEP_H5", "OBSERVABLES", "point_requests", "assemble_sweep", "fit_power_law",
           "lajeunesse_2005", "LAJEUNESSE_2005"]

SWEEP_JSON = "sweep.json"
SWEEP_H5 = "sweep.h5"
#: A point whose measured a misses its target by more than this fraction gets a warning.
ASPECT_RATIO_TOLERANCE = 0.05
LAJEUNESSE_2005 = ("Lajeunesse, Monnier & Homsy (2005), Phys. Fluids 17, 103302, channel experiments: "
                   "(L - L0)/L0 = 1.2 a for a < 2.3, 1.9 a^(2/3) above")
FIT_MODEL = "(L - L0)/L0 = lambda a^alpha"

# point column -> (spread column, unit, how to read it from one run's result.json)
OBSERVABLES = {
    "height_m": ("height_seed_spread_m", "m", lambda s: s["column"]["height_m"]),
    "aspect_ratio": ("aspect_ratio_seed_spread", "", lambda s: s["column"]["aspect_ratio"]),
    "runout_m": ("runout_seed_spread_m", "m", lambda s: s["runout"]["final_m"]),
    "front_m": ("front_seed_spread_m", "m", lambda s: s["runout"].get("front_final_m")),
    "peak_vy_m_s": ("peak_vy_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vy") or {}).get("value_m_s")),
    "peak_vz_m_s": ("peak_vz_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vz") or {}).get("value_m_s")),
}


def point_requests(sweep: SweepRequest) -> list[tuple[int, int, SimulationRequest]]:
    """(point index, seed, request) for every point and seed, points in order, seeds within."""
    out = []
    for index, values in enumerate(sweep.points()):
        body = measurement_body(sweep.point_request(values).as_json())
        for seed in sweep.sweep_seeds():
            out.append((index, seed, SimulationRequest.model_validate({**body, "run": {**body["run"], "seed": seed}})))
    return out


def lajeunesse_2005(aspect_ratio: float) -> float:
    """(L - L0)/L0 of the channel law of Lajeunesse et al. (2005) at a = aspect_ratio."""
    return 1.2 * aspect_ratio if aspect_ratio < 2.3 else 1.9 * aspect_ratio ** (2.0 / 3.0)


def fit_power_law(a: Sequence[float], y: Sequence[float], sigma: Sequence[float] | None = None) -> dict:
    """lambda, alpha of y = lambda a^alpha by scipy.optimize.curve_fit, with standard errors.

    `sigma`: standard errors of y (the seed standard errors of the means). Weighted, the
    covariance takes them as absolute and the standard errors are inflated by
    sqrt(reduced chi^2) where that exceeds 1 (scatter beyond the seed noise: the law
    does not fit that well); unweighted, curve_fit scales the covariance by the
    residuals. Two points give the exact curve and no standard errors (no degree of
    freedom); the start is the straight line through log y against log a.
    """
    from scipy.optimize import OptimizeWarning, curve_fit

    a, y = np.asarray(a, dtype=float), np.asarray(y, dtype=float)
    weighted = sigma is not None
    s = np.asarray(sigma, dtype=float) if weighted else np.ones_like(y)
    if np.all(y > 0) and len(np.unique(a)) >= 2:
        slope, intercept = np.polyfit(np.log(a), np.log(y), 1)
        p0 = (math.exp(intercept), slope)
    else:
        p0 = (1.0, 1.0)
    law = lambda x, lam, alpha: lam * np.power(x, alpha)  # noqa: E731
    dof = len(a) - 2
    with warnings.catch_warnings():
        if dof <= 0:  # no covariance without a degree of freedom: said in the result, not warned
            warnings.simplefilter("ignore", OptimizeWarning)
        popt, pcov = curve_fit(law, a, y, p0=p0, sigma=s if weighted else None, absolute_sigma=weighted,
                               maxfev=20000)
    residual = (y - law(a, *popt)) / s
    chi2 = float(np.sum(residual ** 2) / dof) if dof > 0 else None
    se = corr = None
    if dof > 0 and np.all(np.isfinite(pcov)):
        scale = max(1.0, math.sqrt(chi2)) if weighted else 1.0
        se = np.sqrt(np.diag(pcov)) * scale
        corr = float(pcov[0, 1] / math.sqrt(pcov[0, 0] * pcov[1, 1])) if np.all(np.diag(pcov) > 0) else None
    how = ("scipy.optimize.curve_fit (Levenberg-Marquardt) of the points' seed means against their measured a, "
           + ("weighted by the seed standard errors (spread / sqrt(seeds)) taken as absolute, standard errors "
              "inflated by sqrt(reduced chi^2) where it exceeds 1" if weighted else
              "unweighted (no seed spread), standard errors scaled by the residuals")
           + ("" if se is not None else "; two points: the exact curve, no standard errors"))
    return {"model": FIT_MODEL, "points": int(len(a)), "lambda": float(popt[0]), "alpha": float(popt[1]),
            "lambda_standard_error": None if se is None else float(se[0]),
            "alpha_standard_error": None if se is None else float(se[1]),
            "correlation": None if corr is None else max(-1.0, min(1.0, corr)),
            "reduced_chi_square": chi2 if weighted or chi2 is None else None,
            "weighted": weighted, "method": how}


# --- the table ----------------------------------------------------------------------


def _group(sweep: SweepRequest, runs) -> list[dict[int, dict]]:
    """[{seed: summary}] per point, checking every (point, seed) is there once."""
    points = sweep.points()
    grouped: list[dict[int, dict]] = [{} for _ in points]
    for index, seed, summary in runs:
        if not 0 <= index < len(points):
            raise ValueError(f"run of point {index}: the sweep has {len(points)} points")
        if seed in grouped[index]:
            raise ValueError(f"two runs for point {index}, seed {seed}")
        grouped[index][seed] = summary
    seeds = set(sweep.sweep_seeds())
    for index, by_seed in enumerate(grouped):
        if set(by_seed) != seeds:
            raise ValueError(f"point {index} lacks seeds {sorted(seeds - set(by_seed))}")
    return grouped


def _point_row(index: int, values: dict, seeds: list[int], by_seed: dict[int, dict], reservoir_m: float) -> dict:
    summaries = [by_seed[s] for s in seeds]
    row: dict = {"index": index, "values": dict(values), "seeds": list(seeds),
                 "particle_count": int(summaries[0]["column"]["particle_count"])}
    for key, (spread_key, _, read) in OBSERVABLES.items():
        per_seed = [finite(read(s)) for s in summaries]
        missing = None in per_seed
        row[key] = None if missing else float(np.mean(per_seed))
        row[spread_key] = None if missing else seed_spread(per_seed)
    runout = [float(s["runout"]["final_m"]) for s in summaries]
    normalised = [(L - reservoir_m) / reservoir_m for L in runout]
    row["runout_by_seed_m"] = runout
    row["normalised_runout"] = float(np.mean(normalised))
    row["normalised_runout_seed_spread"] = seed_spread(normalised)
    stops = [finite((s.get("runout") or {}).get("stopped_at_s")) for s in summaries]
    row["stopped_at_s"] = None if None in stops else float(np.mean(stops))
    row["lajeunesse_normalised_runout"] = lajeunesse_2005(row["aspect_ratio"])
    row["cost"] = {"runs": len(summaries),
                   "wall_time_s": max(0.0, sum(s["cost"]["wall_time_s"] - (s["cost"].get("compile_time_s") or 0.0)
                                               for s in summaries)),
                   "particle_steps": int(sum(s["cost"]["particle_steps"] for s in summaries))}
    return row


def _fits(sweep: SweepRequest, rows: list[dict]) -> tuple[list[dict], list[str]]:
    """One fit per line of constant other parameter (one line in a 1-D sweep)."""
    if not sweep.aspect_ratio_swept:
        return [], []
    others = [p.path for p in sweep.parameters if p.path != ASPECT_RATIO]
    lines: dict[tuple, list[dict]] = {}
    for row in rows:
        lines.setdefault(tuple(row["values"][p] for p in others), []).append(row)
    fits, warnings = [], []
    for key, line in lines.items():
        at = dict(zip(others, key))
        label = f" at {', '.join(f'{k} = {v:g}' for k, v in at.items())}" if at else ""
        if len(line) < 2:
            warnings.append(f"no fit{label}: one point (a fit of lambda and alpha needs two, three for errors)")
            continue
        spreads = [r["normalised_runout_seed_spread"] for r in line]
        sigma = None
        if all(s is not None and s > 0 for s in spreads):
            sigma = [s / math.sqrt(len(r["seeds"])) for s, r in zip(spreads, line)]
        try:
            fit = fit_power_law([r["aspect_ratio"] for r in line], [r["normalised_runout"] for r in line], sigma)
        except (RuntimeError, ValueError) as exc:  # curve_fit found no minimum
            warnings.append(f"no fit{label}: {exc}")
            continue
        fits.append({**fit, "at": at})
        if fit["lambda_standard_error"] is None:
            warnings.append(f"fit{label}: two points give lambda and alpha exactly, without standard errors; "
                            "add a third aspect ratio")
    return fits, warnings


def _aspect_warnings(rows: list[dict]) -> list[str]:
    out = []
    for row in rows:
        target = row["values"].get(ASPECT_RATIO)
        if target is not None and abs(row["aspect_ratio"] - target) > ASPECT_RATIO_TOLERANCE * target:
            out.append(f"point {row['index']}: the settled column reached a = {row['aspect_ratio']:.3g} for a "
                       f"target of {target:g} ({row['particle_count']} particles); the fit uses the measured a. "
                       "Set packing_fraction to the column's measured solid fraction to come closer")
    return out


def assemble_sweep(sweep: SweepRequest, runs: Sequence[tuple[int, int, dict]]) -> dict:
    """sweep.json from the point runs' result summaries (pure: no engine, no files).

    `runs` holds (point index, seed, result.json tree) for every entry of
    `point_requests(sweep)`, in any order. Returns the SweepResult tree (validated) with
    `plots` empty: the writer that draws them names them.
    """
    grouped = _group(sweep, runs)
    seeds = sweep.sweep_seeds()
    reservoir_m = sweep.scene.scene.channel.reservoir_length_m
    rows = [_point_row(i, values, seeds, grouped[i], reservoir_m) for i, values in enumerate(sweep.points())]
    fits, fit_warnings = _fits(sweep, rows)
    warnings = _aspect_warnings(rows) + fit_warnings
    warnings += [f"point {i}, seed {seed}: {w}" for i, by_seed in enumerate(grouped)
                 for seed, summary in by_seed.items() for w in summary.get("warnings", [])]
    result = {"schema_version": 1,
              "parameters": [{"path": p.path, "values": list(p.values)} for p in sweep.parameters],
              "seeds": seeds, "packing_fraction": sweep.resolved_packing_fraction(), "points": rows,
              "fit": fits[0] if len(fits) == 1 and len(sweep.parameters) == 1 else None, "fits": fits,
              "reference": LAJEUNESSE_2005 if sweep.aspect_ratio_swept else None, "plots": [],
              "warnings": warnings}
    return SweepResult.model_validate(result).model_dump(mode="json", by_alias=True)
