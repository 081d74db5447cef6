"""Design charts (issue 12, section 1): one scene over one or two parameters, several seeds.

`point_requests` turns a SweepRequest into one ordinary single-seed SimulationRequest per
(point, seed), measuring run-out and peaks only (`runout.study.measurement_body`, as a
study's levels do; a bench-test kind's runs keep outputs [], its block is all they
report); `assemble_sweep` turns their result summaries into sweep.json: per
point the seed means of the measured column height and aspect ratio, run-out L, the
normalised run-out (L - L0)/L0, the front and the peaks, each with its seed spread (sample
standard deviation), and the cost. For an aspect-ratio sweep it fits

    (L - L0) / L0 = lambda a^alpha

to the points' seed means against their measured a (`fit_power_law`, scipy's curve_fit,
weighted by the seed standard errors) and sets it beside the quasi-2D channel experiments of
Lube et al. (2005): 1.2 a for a < 2.3, 1.9 a^(2/3) above (`lube_2005`). The
experiments measure the deposit's extent, so the same law is also fitted to the toe
(`toe_fit`, runout.toe_final_m), the like-for-like comparison; L at 95 % of the mass falls
short of the toe.

A bench-test kind (issue 27: cylinder_lift, hopper_discharge, rotating_drum) has its own
observables: per point the seed mean, seed spread and per-seed values of every numeric
field of the kind's block (the heap's angle_of_repose_deg, the discharge's mass_flow_kg_s,
the drum's dynamic_angle_deg, ...), the first seed's whole block, the particle count and the
cost (`_kind_point_row`); `headline` names the observable its chart shows (HEADLINES). A
cylinder-lift aspect-ratio sweep fits (R_inf - R0)/R0 = lambda a^alpha the same way, beside
Lube et al. (2004)'s axisymmetric law (engine.verification.correlations.lube_runout_ratio),
and the same law to the heap's edge (`normalised_edge`, in `toe_fit`: the deposit's extent,
which Lube et al. measure; R_inf at 95 % of the mass falls short of it).

Both are pure (no engine, no files): the service fans the point requests out as child
jobs and assembles the same sweep.json from their summaries (worker.jobdriver);
runout.sweep_runner runs them locally and writes the files.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from functools import partial

import numpy as np

from api_schemas.request import SimulationRequest
from api_schemas.result_kinds import KIND_BLOCKS, KIND_HEADLINES, flat_block
from api_schemas.sweep import ASPECT_RATIO, SweepRequest, SweepResult
from runout.study import _finite as finite
from runout.study import _spread as seed_spread
from runout.study import UNIT_SUFFIXES, kind_measurement_body, measurement_body, unit_of

__all__ = ["SWEEP_JSON", "SWEEP_H5", "OBSERVABLES", "HEADLINES", "point_requests", "assemble_sweep",
           "fit_power_law", "lube_2005", "LUBE_2005", "LUBE_2004", "UNIT_SUFFIXES", "unit_of"]

SWEEP_JSON = "sweep.json"
SWEEP_H5 = "sweep.h5"
#: A point whose measured a misses its target by more than this fraction gets a warning.
ASPECT_RATIO_TOLERANCE = 0.05
#: Lube, Huppert, Sparks & Freundt (2005); older sweeps credit it to Lajeunesse, Monnier &
#: Homsy (2005, Phys. Fluids 17, 103302), who state their own constants (docs/sweeps.md).
LUBE_2005 = ("Lube, Huppert, Sparks & Freundt (2005), Phys. Rev. E 72, 041301, quasi-2D channel experiments: "
             "(L - L0)/L0 = 1.2 a for a < 2.3, 1.9 a^(2/3) above, L the deposit's extent (compare toe_fit, "
             "the toe's; fit is L at 95 % of the mass, which falls short of the toe)")
FIT_MODEL = "(L - L0)/L0 = lambda a^alpha"
#: The same law of the deposit's toe (runout.toe_final_m), the run-out the channel experiments measure.
TOE_FIT_MODEL = "(toe - L0)/L0 = lambda a^alpha"
LUBE_2004 = ("Lube, Huppert, Sparks & Hallworth (2004), J. Fluid Mech. 508, 175, axisymmetric collapses: "
             "(R_inf - R0)/R0 = 1.24 a for a < 1.7, 1.6 a^(1/2) above")
LIFT_FIT_MODEL = "(R_inf - R0)/R0 = lambda a^alpha"
#: The same law of a heap's edge (heap.edge_radius_m), the extent Lube et al. 2004 measure.
EDGE_FIT_MODEL = "(R_edge - R0)/R0 = lambda a^alpha"
#: The observable a kind's sweep charts (plots/<name>.png); a kind not here charts its block's
#: first numeric field.
HEADLINES = {kind: name for kind, name in KIND_HEADLINES.items() if name is not None}
#: A cylinder lift's derived observable: (R_inf - R0) / R0 of each run.
NORMALISED_RUNOUT = "normalised_runout"
#: ... and (R_edge - R0) / R0, its deposit's edge (runs made before the edge have none).
NORMALISED_EDGE = "normalised_edge"
# point column -> (spread column, unit, how to read it from one run's result.json)
OBSERVABLES = {
    "height_m": ("height_seed_spread_m", "m", lambda s: s["column"]["height_m"]),
    "aspect_ratio": ("aspect_ratio_seed_spread", "", lambda s: s["column"]["aspect_ratio"]),
    "runout_m": ("runout_seed_spread_m", "m", lambda s: s["runout"]["final_m"]),
    "front_m": ("front_seed_spread_m", "m", lambda s: s["runout"].get("front_final_m")),
    "toe_m": ("toe_seed_spread_m", "m", lambda s: s["runout"].get("toe_final_m")),
    "peak_vy_m_s": ("peak_vy_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vy") or {}).get("value_m_s")),
    "peak_vz_m_s": ("peak_vz_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vz") or {}).get("value_m_s")),
}


def point_requests(sweep: SweepRequest) -> list[tuple[int, int, SimulationRequest]]:
    """(point index, seed, request) for every point and seed, points in order, seeds within."""
    out = []
    as_run = measurement_body if sweep.scene.is_column else kind_measurement_body
    for index, values in enumerate(sweep.points()):
        body = as_run(sweep.point_request(values).as_json())
        for seed in sweep.sweep_seeds():
            out.append((index, seed, SimulationRequest.model_validate({**body, "run": {**body["run"], "seed": seed}})))
    return out


def lube_2005(aspect_ratio: float) -> float:
    """(L - L0)/L0 of the quasi-2D channel law of Lube et al. (2005, Phys. Rev. E 72, 041301)
    at a = aspect_ratio."""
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
    toes = [finite((s.get("runout") or {}).get("toe_final_m")) for s in summaries]
    toes_normalised = None if None in toes else [(t - reservoir_m) / reservoir_m for t in toes]
    row["normalised_toe_runout"] = None if toes_normalised is None else float(np.mean(toes_normalised))
    row["normalised_toe_runout_seed_spread"] = None if toes_normalised is None else seed_spread(toes_normalised)
    stops = [finite((s.get("runout") or {}).get("stopped_at_s")) for s in summaries]
    row["stopped_at_s"] = None if None in stops else float(np.mean(stops))
    row["lube_2005_normalised_runout"] = lube_2005(row["aspect_ratio"])
    row["lajeunesse_normalised_runout"] = row["lube_2005_normalised_runout"]  # its former name, kept
    row["cost"] = _cost(summaries)
    return row


def _column_measured(row: dict) -> tuple[float | None, float | None, float | None]:
    """(measured a, normalised run-out, its seed spread) of a column's point."""
    return row["aspect_ratio"], row["normalised_runout"], row["normalised_runout_seed_spread"]


def _column_toe_measured(row: dict) -> tuple[float | None, float | None, float | None]:
    """(measured a, normalised toe run-out, its seed spread) of a column's point."""
    return row["aspect_ratio"], row["normalised_toe_runout"], row["normalised_toe_runout_seed_spread"]


def _lift_measured(row: dict, name: str = NORMALISED_RUNOUT) -> tuple[float | None, float | None, float | None]:
    """(measured a = H0 / R0, the observable `name` ((R_inf - R0) / R0 by default), its seed
    spread) of a cylinder lift's point."""
    a, y = row["observables"].get("aspect_ratio") or {}, row["observables"].get(name) or {}
    return a.get("mean"), y.get("mean"), y.get("seed_spread")


def _fits(sweep: SweepRequest, rows: list[dict], measured=_column_measured,
          model: str = FIT_MODEL) -> tuple[list[dict], list[str]]:
    """One fit per line of constant other parameter (one line in a 1-D sweep); `measured`
    reads a point's (a, y, seed spread of y)."""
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
        unmeasured = [r["index"] for r in line if None in measured(r)[:2]]
        if unmeasured:
            warnings.append(f"points {unmeasured}{label}: no measured a or run-out; left out of the fit")
            line = [r for r in line if r["index"] not in unmeasured]
        if len(line) < 2:
            warnings.append(f"no fit{label}: one point (a fit of lambda and alpha needs two, three for errors)")
            continue
        spreads = [measured(r)[2] for r in line]
        sigma = None
        if all(s is not None and s > 0 for s in spreads):
            sigma = [s / math.sqrt(len(r["seeds"])) for s, r in zip(spreads, line)]
        try:
            fit = fit_power_law([measured(r)[0] for r in line], [measured(r)[1] for r in line], sigma)
        except (RuntimeError, ValueError) as exc:  # curve_fit found no minimum
            warnings.append(f"no fit{label}: {exc}")
            continue
        fits.append({**fit, "model": model, "at": at})
        if fit["lambda_standard_error"] is None:
            warnings.append(f"fit{label}: two points give lambda and alpha exactly, without standard errors; "
                            "add a third aspect ratio")
    return fits, warnings


def _aspect_warnings(rows: list[dict], measured=_column_measured) -> list[str]:
    out = []
    for row in rows:
        target = row["values"].get(ASPECT_RATIO)
        a = measured(row)[0]
        if target is not None and a is not None and abs(a - target) > ASPECT_RATIO_TOLERANCE * target:
            out.append(f"point {row['index']}: the settled column reached a = {a:.3g} for a "
                       f"target of {target:g} ({row['particle_count']} particles); the fit uses the measured a. "
                       "Set packing_fraction to the column's measured solid fraction to come closer")
    return out


# --- a bench-test kind's table (issue 27) -------------------------------------------


def _block_name(kind: str) -> str:
    return KIND_BLOCKS.get(kind, kind)  # the key of the kind's block in its result.json


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _block_fields(block: str, headline: str | None, grouped: list[dict[int, dict]]) -> list[str]:
    """The numeric scalar fields of the block (flat_block's names) in any run of the sweep, in
    the block's order; the headline always (when the block has it), null as it may be."""
    names: list[str] = []
    for by_seed in grouped:
        for summary in by_seed.values():
            for key, value in flat_block(summary.get(block)).items():
                if key not in names and (_is_number(value) or key == headline):
                    names.append(key)
    return names


def _observable(per_seed: list[float | None]) -> dict:
    """Mean and seed spread (null when a seed has no value) and the per-seed values."""
    missing = None in per_seed
    return {"mean": None if missing else float(np.mean(per_seed)),
            "seed_spread": None if missing else seed_spread(per_seed), "by_seed": list(per_seed)}


def _cost(summaries: list[dict]) -> dict:
    return {"runs": len(summaries),
            "wall_time_s": max(0.0, sum(s["cost"]["wall_time_s"] - (s["cost"].get("compile_time_s") or 0.0)
                                        for s in summaries)),
            "particle_steps": int(sum(s["cost"]["particle_steps"] for s in summaries))}


def _kind_point_row(index: int, values: dict, seeds: list[int], by_seed: dict[int, dict], block: str,
                    fields: list[str], lift: bool) -> dict:
    summaries = [by_seed[s] for s in seeds]
    blocks = [s.get(block) or {} for s in summaries]
    flat = [flat_block(b) for b in blocks]
    observables = {name: _observable([finite(b.get(name)) if _is_number(b.get(name)) else None for b in flat])
                   for name in fields}
    row: dict = {"index": index, "values": dict(values), "seeds": list(seeds),
                 "particle_count": int(summaries[0]["fill"]["particle_count"]), "observables": observables}
    if lift:  # (R_inf - R0) / R0 of each run, and Lube et al. (2004) at the measured a
        from engine.verification.correlations import lube_runout_ratio

        for name, radius in ((NORMALISED_RUNOUT, "runout_radius_m"), (NORMALISED_EDGE, "edge_radius_m")):
            if all(_is_number(b.get(radius)) for b in blocks):  # runs from before the edge have none
                observables[name] = _observable([
                    (b[radius] - b["cylinder_radius_m"]) / b["cylinder_radius_m"] for b in blocks])
        a = observables.get("aspect_ratio", {}).get("mean")
        row["lube_normalised_runout"] = float(lube_runout_ratio(a)) if a is not None and a > 0 else None
    stops = [finite((s.get("numerics") or {}).get("stopped_at_s")) for s in summaries]
    row["stopped_at_s"] = None if None in stops else float(np.mean(stops))
    row["particles_lost"] = int(sum(s.get("particles_lost") or 0 for s in summaries))
    row[block] = blocks[0]
    row["cost"] = _cost(summaries)
    return row


def _assemble_kind(sweep: SweepRequest, grouped: list[dict[int, dict]]) -> dict:
    """sweep.json of a bench-test kind: its block's observables per point (see the module docstring)."""
    kind = sweep.scene.scene_kind
    block = _block_name(kind)
    seeds = sweep.sweep_seeds()
    lift = kind == "cylinder_lift"
    fields = _block_fields(block, HEADLINES.get(kind), grouped)
    rows = [_kind_point_row(i, values, seeds, grouped[i], block, fields, lift)
            for i, values in enumerate(sweep.points())]
    headline = HEADLINES.get(kind) if HEADLINES.get(kind) in fields else (fields[0] if fields else None)
    fits, fit_warnings = _fits(sweep, rows, _lift_measured, LIFT_FIT_MODEL) if lift else ([], [])
    warnings = (_aspect_warnings(rows, _lift_measured) if lift else []) + fit_warnings
    edged = lift and any(NORMALISED_EDGE in r["observables"] for r in rows)
    extent: dict = {}
    if edged:  # the deposit's extent, as the experiments measure it (a heap's edge; the channel's toe)
        edge_fits, edge_warnings = _fits(sweep, rows, partial(_lift_measured, name=NORMALISED_EDGE), EDGE_FIT_MODEL)
        warnings += [f"edge {w}" for w in edge_warnings if w not in fit_warnings]
        extent = {"toe_fit": edge_fits[0] if len(edge_fits) == 1 and len(sweep.parameters) == 1 else None,
                  "toe_fits": edge_fits}
    warnings += [f"point {i}, seed {seed}: {w}" for i, by_seed in enumerate(grouped)
                 for seed, summary in by_seed.items() for w in summary.get("warnings", [])]
    return {"schema_version": 1, "scene_kind": kind, "block": block, "headline": headline,
            "parameters": [{"path": p.path, "values": list(p.values)} for p in sweep.parameters],
            "seeds": seeds, "packing_fraction": sweep.resolved_packing_fraction(), "points": rows,
            "fit": fits[0] if len(fits) == 1 and len(sweep.parameters) == 1 else None, "fits": fits, **extent,
            "reference": LUBE_2004 if sweep.aspect_ratio_swept else None, "plots": [], "warnings": warnings}


def assemble_sweep(sweep: SweepRequest, runs: Sequence[tuple[int, int, dict]]) -> dict:
    """sweep.json from the point runs' result summaries (pure: no engine, no files).

    `runs` holds (point index, seed, result.json tree) for every entry of
    `point_requests(sweep)`, in any order. Returns the SweepResult tree (validated) with
    `plots` empty: the writer that draws them names them. A bench-test kind's runs are its
    result.json (api_schemas.result_kinds.KindResult): its points carry its block. The
    keys the column's sweep.json has never had (scene_kind, block, headline) stay out of
    it (exclude_unset), so it reads as it always has.
    """
    grouped = _group(sweep, runs)
    if not sweep.scene.is_column:
        result = _assemble_kind(sweep, grouped)
        return SweepResult.model_validate(result).model_dump(mode="json", by_alias=True, exclude_unset=True)
    seeds = sweep.sweep_seeds()
    reservoir_m = sweep.scene.scene.channel.reservoir_length_m
    rows = [_point_row(i, values, seeds, grouped[i], reservoir_m) for i, values in enumerate(sweep.points())]
    fits, fit_warnings = _fits(sweep, rows)
    toe_fits, toe_warnings = _fits(sweep, rows, _column_toe_measured, TOE_FIT_MODEL)
    warnings = _aspect_warnings(rows) + fit_warnings + [f"toe {w}" for w in toe_warnings if w not in fit_warnings]
    warnings += [f"point {i}, seed {seed}: {w}" for i, by_seed in enumerate(grouped)
                 for seed, summary in by_seed.items() for w in summary.get("warnings", [])]
    result = {"schema_version": 1,
              "parameters": [{"path": p.path, "values": list(p.values)} for p in sweep.parameters],
              "seeds": seeds, "packing_fraction": sweep.resolved_packing_fraction(), "points": rows,
              "fit": fits[0] if len(fits) == 1 and len(sweep.parameters) == 1 else None, "fits": fits,
              "toe_fit": toe_fits[0] if len(toe_fits) == 1 and len(sweep.parameters) == 1 else None,
              "toe_fits": toe_fits,
              "reference": LUBE_2005 if sweep.aspect_ratio_swept else None, "plots": [],
              "warnings": warnings}
    return SweepResult.model_validate(result).model_dump(mode="json", by_alias=True, exclude_unset=True)
