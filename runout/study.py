"""Error against run time (issue 5): one scene on a ladder of time steps, several seeds.

A study answers "how much accuracy does each extra second buy?". It runs the scene at every
`levels_dt_fraction_of_tc` (coarse to fine) for every seed, and tabulates per level the
cost (dt, steps, particle-steps, wall time) and the answer (run-out, peak v_y, peak v_z),
each with

- its error against the finest level: |mean over seeds - mean at the finest level|, both
  means over the same seeds. DEM packings are chaotic: a change of dt changes the packing
  of a given seed as much as a change of seed does, so the time-step error is a
  systematic shift of the seed mean, not a per-seed difference (which would never drop
  below the packing scatter);
- its seed spread: the sample standard deviation over seeds (null with one seed);
- a Richardson-style estimate of the finest level's remaining error from the observed
  order p of the three finest levels, assuming value(dt) = value* + C dt^p;
- `dominant_error`: whether that remaining time-step error or the seed spread is larger;
- when the runs stop at rest (run.stop_at_rest), what the stop changed
  (`estimates.stop_at_rest`): one extra reference run, the coarsest level's first seed
  again but to end_time_s, against its stopped twin. They take the same steps up to the
  stop, so one pair measures the deposit's change after the stop without seed noise, at
  the cheapest level (a full t_c/10 run costs about a tenth of a t_c/100 one).

`level_requests` and `assemble_study` are pure (no engine, no files), so the service's
`POST /v1/studies` fans the level requests out as ordinary jobs and assembles the same
study.json from their summaries; `runout.study_runner` runs them locally (the CLI)
and writes the files, for the CLI and the worker alike.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence

import numpy as np

from api_schemas.request import SimulationRequest
from api_schemas.study import StudyRequest, StudyResult

__all__ = ["STUDY_JSON", "STUDY_H5", "WORK_PRECISION_PNG", "level_requests", "assemble_study", "measurement_body",
           "observed_order", "richardson_estimate", "difference_standard_error",
           "needs_stop_reference", "is_stop_reference", "QUANTITY_UNITS"]

STUDY_JSON = "study.json"
STUDY_H5 = "study.h5"
WORK_PRECISION_PNG = "work_precision.png"
#: Outputs every level runs: run-out is always computed, peaks need the fields internally.
STUDY_OUTPUTS = ["runout", "peaks"]
#: A difference between two level means counts as resolved when it exceeds this many
#: standard errors of that difference (seed noise); below it no order is claimed.
NOISE_SIGMAS = 2.0
#: Orders searched for the observed convergence order (|p| beyond this is not believable).
MAX_ORDER = 10.0

# value column -> (error column, seed-spread column, unit, how to read it from a summary)
_QUANTITIES: dict[str, tuple[str, str, str, Callable[[dict], float | None]]] = {
    "runout_m": ("runout_error_m", "runout_seed_spread_m", "m",
                 lambda s: s["runout"]["final_m"]),
    "peak_vy_m_s": ("peak_vy_error_m_s", "peak_vy_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vy") or {}).get("value_m_s")),
    "peak_vz_m_s": ("peak_vz_error_m_s", "peak_vz_seed_spread_m_s", "m/s",
                    lambda s: ((s.get("peaks") or {}).get("vz") or {}).get("value_m_s")),
}
#: Unit of every value, error and spread column (study.h5's `units` attributes).
QUANTITY_UNITS: dict[str, str] = {column: unit for key, (error, spread, unit, _) in _QUANTITIES.items()
                                  for column in (key, error, spread)}


# --- the ladder ---------------------------------------------------------------------


def level_requests(study: StudyRequest) -> list[tuple[float, int, SimulationRequest]]:
    """One ordinary SimulationRequest per (level, seed), coarse to fine, seeds in order,
    and, when the runs may stop at rest, one reference run last (`needs_stop_reference`).

    Each is the study's scene at `dt_fraction_of_tc = level` with a single seed and the
    outputs a study reads (run-out and peaks); trajectories and profiles are dropped, they
    would only cost time.
    """
    body = study.as_json()
    body.pop("levels_dt_fraction_of_tc", None)
    body.pop("seeds", None)
    body = measurement_body(body, drop_run=("dt_s",)) if study.is_column else kind_measurement_body(body, ("dt_s",))
    run = body["run"]
    requests = []
    for fraction in study.levels_dt_fraction_of_tc:
        for seed in study.study_seeds():
            level_body = {**body, "run": {**run, "dt_fraction_of_tc": fraction, "seed": seed}}
            requests.append((fraction, seed, SimulationRequest.model_validate(level_body)))
    if needs_stop_reference(study):
        fraction, seed, first = requests[0]
        reference = first.as_json()
        reference["run"]["stop_at_rest"] = False
        requests.append((fraction, seed, SimulationRequest.model_validate(reference)))
    return requests


def measurement_body(body: dict, drop_run: tuple[str, ...] = ()) -> dict:
    """A request's JSON as one run that measures L and the peaks (studies, sweeps): the
    outputs run-out and peaks only (profiles, stored fields and trajectories would only
    cost time), one seed, no companion run; also without the run keys in `drop_run`."""
    body = {**body, "outputs": list(STUDY_OUTPUTS)}
    body["observables"] = {k: v for k, v in body.get("observables", {}).items() if k != "profiles"}
    body["run"] = {k: v for k, v in body["run"].items()
                   if k not in ("companion_run", "trajectory_interval_s", "seeds", *drop_run)}
    return body


def kind_measurement_body(body: dict, drop_run: tuple[str, ...] = ()) -> dict:
    """measurement_body for a scene kind: its own block is all it computes (outputs [], no
    frames), one seed, no companion run."""
    body = {**body, "outputs": []}
    body["run"] = {k: v for k, v in body["run"].items()
                   if k not in ("companion_run", "trajectory_interval_s", "seeds", *drop_run)}
    return body


def needs_stop_reference(study: StudyRequest) -> bool:
    """Whether the level runs may stop at rest, so that the study measures what that changes.

    Then `level_requests` ends with one reference run: the first request (coarsest level,
    first seed) again, with run.stop_at_rest false. A run no longer than run.rest.window_s
    can never be at rest, so it needs none.
    """
    return study.is_column and study.run.stop_at_rest and study.run.end_time_s > study.run.rest.window_s


def is_stop_reference(summary: dict) -> bool:
    """A result.json that ran to end_time_s on purpose (run.stop_at_rest false)."""
    rest = (summary.get("runout") or {}).get("rest_criterion") or {}
    return rest.get("stop_at_rest") is False


# --- convergence order and Richardson extrapolation ---------------------------------


def observed_order(h_m: Sequence[float], values: Sequence[float]) -> float | None:
    """Order p with value(h) = value* + C h^p through three points (h fine to coarse).

    Solves (v3 - v2) / (v2 - v1) = (h3^p - h2^p) / (h2^p - h1^p), which for a geometric
    ladder h3/h2 = h2/h1 = r is p = log((v3 - v2)/(v2 - v1)) / log(r). The right side
    increases monotonically in p, so the root is unique. None when the differences vanish,
    change sign (non-monotone: the model does not hold) or p lies outside +-MAX_ORDER.
    """
    h1, h2, h3 = map(float, h_m)
    v1, v2, v3 = map(float, values)
    d21, d32 = v2 - v1, v3 - v2
    if d21 == 0.0 or d32 == 0.0 or (d21 > 0.0) != (d32 > 0.0):
        return None
    q = d32 / d21
    a, b = h2 / h1, h3 / h1
    if math.isclose(b / a, a, rel_tol=1e-9):
        p = math.log(q) / math.log(a)
        return p if abs(p) <= MAX_ORDER else None

    def mismatch(p: float) -> float:
        if abs(p) < 1e-12:  # the p -> 0 limit
            return math.log(b / a) / math.log(a) - q
        return (b ** p - a ** p) / (a ** p - 1.0) - q

    lo, hi = mismatch(-MAX_ORDER), mismatch(MAX_ORDER)
    if lo > 0.0 or hi < 0.0:
        return None
    from scipy.optimize import brentq  # here: scipy costs 0.3-0.4 s to import, and every run imports this module

    return float(brentq(mismatch, -MAX_ORDER, MAX_ORDER, xtol=1e-14, rtol=1e-14))


def richardson_estimate(h_m: Sequence[float], values: Sequence[float],
                        noise: Sequence[float | None] | None = None) -> dict:
    """The RichardsonEstimate block for the three finest levels (h fine to coarse).

    `noise[i]` is the standard error of the difference values[i+1] - values[i] from the
    seed spread (None when unknown, e.g. one seed). With order p > 0 the finest level's
    remaining error is |v2 - v1| / ((h2/h1)^p - 1) and the extrapolated value
    v1 - (v2 - v1) / ((h2/h1)^p - 1). Every null comes with the reason in `note`.
    """
    def none(note: str, order: float | None = None) -> dict:
        return {"observed_order": order, "remaining_error": None, "extrapolated_value": None,
                "note": note}

    if len(h_m) < 3:
        return none("needs at least three levels to observe a convergence order")
    if len(h_m) > 3 or len(values) != 3:
        raise ValueError("richardson_estimate takes the three finest levels")
    v1, v2, v3 = map(float, values)
    diffs = (v2 - v1, v3 - v2)
    notes = []
    if noise is not None and all(n is not None for n in noise):
        for d, n, pair in zip(diffs, noise, ("two finest", "next coarser two")):
            if abs(d) <= NOISE_SIGMAS * n:
                return none(f"not resolved: the difference between the {pair} levels "
                            f"({abs(d):.3g}) is within {NOISE_SIGMAS:g} standard errors of the "
                            f"seed noise ({NOISE_SIGMAS * n:.3g}); run more seeds or coarser levels")
    else:
        notes.append("one seed: differences could not be checked against the packing scatter")
    p = observed_order(h_m, values)
    if p is None:
        return none("convergence is not monotone over the three finest levels "
                    "(or the differences vanish): no order can be observed")
    if p <= 0.0:
        return none(f"observed order {p:.3g} <= 0: the value does not converge as dt shrinks", p)
    factor = (float(h_m[1]) / float(h_m[0])) ** p - 1.0
    remaining = abs(diffs[0]) / factor
    return {"observed_order": p, "remaining_error": remaining,
            "extrapolated_value": v1 - diffs[0] / factor, "note": "; ".join(notes) or None}


# --- the table ----------------------------------------------------------------------


def _finite(value) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def _spread(values: list[float]) -> float | None:
    """Sample standard deviation over seeds; None with one seed."""
    return float(np.std(values, ddof=1)) if len(values) >= 2 else None


def _group(study: StudyRequest, runs) -> dict[float, dict[int, dict]]:
    """{fraction: {seed: summary}}, checking that every (level, seed) is there once."""
    grouped: dict[float, dict[int, dict]] = {f: {} for f in study.levels_dt_fraction_of_tc}
    for fraction, seed, summary in runs:
        if fraction not in grouped:
            raise ValueError(f"run at dt_fraction_of_tc = {fraction:g} is not a level of the study")
        if seed in grouped[fraction]:
            raise ValueError(f"two runs for level {fraction:g}, seed {seed}")
        grouped[fraction][seed] = summary
    seeds = set(study.study_seeds())
    for fraction, by_seed in grouped.items():
        if set(by_seed) != seeds:
            raise ValueError(f"level {fraction:g} lacks seeds {sorted(seeds - set(by_seed))}")
    return grouped


def _level_row(fraction: float, seeds: list[int], by_seed: dict[int, dict]) -> dict:
    """Costs per run (mean over seeds) and the per-seed values of one level."""
    row = _level_costs(fraction, seeds, by_seed)
    summaries = [by_seed[s] for s in seeds]
    stops = [_finite((s.get("runout") or {}).get("stopped_at_s")) for s in summaries]
    row["stopped_at_s"] = None if None in stops else float(np.mean(stops))
    for key, (*_, read) in _QUANTITIES.items():
        per_seed = [_finite(read(s)) for s in summaries]
        row[key] = None if None in per_seed else per_seed
    return row


def _level_costs(fraction: float, seeds: list[int], by_seed: dict[int, dict]) -> dict:
    """A level's costs per run, mean over its seeds."""
    summaries = [by_seed[s] for s in seeds]
    # One-off kernel loading (cost.compile_time_s) is not a cost of the time step.
    wall = [s["cost"]["wall_time_s"] - (s["cost"].get("compile_time_s") or 0.0) for s in summaries]
    row = {
        "dt_fraction_of_tc": fraction,
        "dt_s": float(summaries[0]["numerics"]["dt_s"]),
        "steps": int(round(np.mean([s["numerics"]["steps"] for s in summaries]))),
        "particle_steps": int(round(np.mean([s["cost"]["particle_steps"] for s in summaries]))),
        "wall_time_s": max(float(np.mean(wall)), 0.0),
        "seeds": list(seeds),
    }
    return row


def _fill_errors(rows: list[dict], key: str) -> list[float | None] | None:
    """Replace the per-seed list under `key` by its mean and add the error and seed-spread
    columns; returns the spreads (None when a seed lacks the value: all columns null)."""
    error_key, spread_key, *_ = _QUANTITIES[key]
    per_seed = [row[key] for row in rows]
    if any(v is None for v in per_seed):
        for row in rows:
            row.update({key: None, error_key: None, spread_key: None})
        return None
    means = [float(np.mean(v)) for v in per_seed]
    spreads = [_spread(v) for v in per_seed]
    for i, row in enumerate(rows):
        row[key] = means[i]
        row[error_key] = abs(means[i] - means[-1]) if i < len(rows) - 1 else None
        row[spread_key] = spreads[i]
    return spreads


def difference_standard_error(spread_a: float | None, spread_b: float | None, n_seeds: int) -> float | None:
    """Standard error of the difference of two level means from their seed spreads."""
    if spread_a is None or spread_b is None:
        return None
    return math.sqrt((spread_a ** 2 + spread_b ** 2) / n_seeds)


def _dominant(rows: list[dict], richardson: dict, noise_m: float | None,
              n_seeds: int) -> tuple[str | None, str]:
    """Which error is larger at the finest level, for run-out, and why (human-readable).

    `noise_m` is the standard error of the difference between the two finest levels' means.
    A difference within NOISE_SIGMAS of it is not a measured time-step error: the verdict
    is then "seed", said as "not resolved", never "time_step".
    """
    return _verdict(rows[-1]["runout_seed_spread_m"], rows[-2]["runout_error_m"],
                    richardson["runout_m"]["remaining_error"], noise_m, n_seeds, "run-out", "Run-out", "m")


def _verdict(spread: float | None, difference: float, remaining: float | None, noise: float | None,
             n_seeds: int, name: str, title: str, unit: str) -> tuple[str | None, str]:
    """_dominant's verdict for one observable `name` (`title` starting a sentence) in `unit`."""
    if remaining is not None:
        dt_error, how = remaining, "Richardson estimate of the finest level's error"
    else:
        dt_error = difference
        how = ("difference between the two finest levels, an upper bound of the finest level's "
               "error while it converges at order >= 1 with a level ratio >= 2")
    if spread is None:
        return None, (f"dominant error unknown (one seed): {name} time-step error at the finest "
                      f"level {dt_error:.3g} {unit} ({how}); add seeds to compare with the packing spread")
    if remaining is None and noise is not None and difference <= NOISE_SIGMAS * noise:
        return "seed", (
            f"dominant error: seed. The time-step error of {name} is not resolved at these levels: "
            f"the two finest levels differ by {difference:.3g} {unit}, within {NOISE_SIGMAS:g} standard "
            f"errors ({NOISE_SIGMAS * noise:.3g} {unit}) of the seed noise, while one run scatters by "
            f"{spread:.3g} {unit} (sample std over {n_seeds} seeds); more seeds, not a finer dt, sharpen "
            "the answer (and would resolve the time-step error)")
    verdict = "time_step" if dt_error > spread else "seed"
    text = (f"dominant error: {verdict}. {title} time-step error at the finest level "
            f"{dt_error:.3g} {unit} ({how}) against a seed spread of {spread:.3g} {unit} (sample std over "
            f"{n_seeds} seeds)")
    if verdict == "seed":
        text += ("; the time-step error is below the packing scatter: a finer dt does not make a "
                 "single run more accurate, more seeds do")
    else:
        text += "; refine dt (add a finer level) before adding seeds"
    return verdict, text


def assemble_study(study: StudyRequest, runs: Sequence[tuple[float, int, dict]]) -> dict:
    """study.json from the level runs' result summaries (pure: no engine, no files).

    `runs` holds (dt_fraction_of_tc, seed, result.json tree) for every pair of
    `level_requests(study)`, in any order. Returns the StudyResult tree (validated), with
    `work_precision_plot` null: the writer that draws it sets the file name.
    """
    if not study.is_column:
        return _assemble_kind_study(study, runs)
    seeds = study.study_seeds()
    references = [run for run in runs if is_stop_reference(run[2])] if needs_stop_reference(study) else []
    grouped = _group(study, [run for run in runs if not any(run is r for r in references)])
    fractions = list(study.levels_dt_fraction_of_tc)  # coarse to fine
    rows = [_level_row(f, seeds, grouped[f]) for f in fractions]
    for row in rows:
        row["runout_by_seed_m"] = list(row["runout_m"])
    h = [row["dt_s"] for row in rows][::-1]  # fine to coarse
    richardson, noise_by_key = {}, {}
    for key in _QUANTITIES:
        spreads = _fill_errors(rows, key)
        if spreads is None:
            continue
        values = [row[key] for row in rows][::-1]
        spreads = spreads[::-1]
        noise = [difference_standard_error(spreads[i], spreads[i + 1], len(seeds))
                 for i in range(min(2, len(rows) - 1))]
        noise_by_key[key] = noise[0]
        richardson[key] = richardson_estimate(h[:3], values[:3], noise)
    dominant, dominant_text = _dominant(rows, richardson, noise_by_key["runout_m"], len(seeds))
    estimates = _stop_estimates(study, grouped, references)
    warnings = [dominant_text] + _stop_warnings(estimates, rows[-1]) + _run_warnings(grouped)
    result = {"schema_version": 1, "levels": rows, "richardson": richardson,
              "dominant_error": dominant, "work_precision_plot": None, "estimates": estimates,
              "warnings": warnings}
    return StudyResult.model_validate(result).model_dump(mode="json")


def _assemble_kind_study(study: StudyRequest, runs: Sequence[tuple[float, int, dict]]) -> dict:
    """study.json of a scene kind (KindStudyResult): per level the costs and every numeric
    observable of its block that all seeds of all levels reported, each with its error
    against the finest level and its seed spread; a Richardson estimate per observable; the
    dominant error of the headline (api_schemas.result_kinds.KIND_HEADLINES, else the
    block's first observable)."""
    from api_schemas.result_kinds import KIND_BLOCKS, KIND_HEADLINES, kind_numbers
    from api_schemas.study import KindStudyResult

    kind = study.scene_kind
    block = KIND_BLOCKS[kind]
    seeds = study.study_seeds()
    grouped = _group(study, runs)
    fractions = list(study.levels_dt_fraction_of_tc)  # coarse to fine
    numbers = {f: {seed: kind_numbers(grouped[f][seed].get(block)) for seed in seeds} for f in fractions}
    first = numbers[fractions[0]][seeds[0]]
    names = [k for k in first if all(k in numbers[f][seed] for f in fractions for seed in seeds)]
    rows = []
    for f in fractions:
        row = _level_costs(f, seeds, grouped[f])
        stops = [_finite((grouped[f][seed].get("numerics") or {}).get("stopped_at_s")) for seed in seeds]
        row["stopped_at_s"] = None if None in stops else float(np.mean(stops))
        row["observables"] = {k: {"by_seed": [numbers[f][seed][k] for seed in seeds]} for k in names}
        rows.append(row)
    h = [row["dt_s"] for row in rows][::-1]  # fine to coarse
    richardson, noise_of = {}, {}
    for k in names:
        means = [float(np.mean(row["observables"][k]["by_seed"])) for row in rows]
        spreads = [_spread(row["observables"][k]["by_seed"]) for row in rows]
        for i, row in enumerate(rows):
            row["observables"][k].update(value=means[i], seed_spread=spreads[i],
                                         error=abs(means[i] - means[-1]) if i < len(rows) - 1 else None)
        fine_spreads = spreads[::-1]
        noise = [difference_standard_error(fine_spreads[i], fine_spreads[i + 1], len(seeds))
                 for i in range(min(2, len(rows) - 1))]
        noise_of[k] = noise[0] if noise else None
        richardson[k] = richardson_estimate(h[:3], means[::-1][:3], noise)
    headline = KIND_HEADLINES.get(kind) if KIND_HEADLINES.get(kind) in names else (names[0] if names else None)
    dominant, warnings = None, []
    if headline is not None and len(rows) >= 2:
        finest = rows[-1]["observables"][headline]
        unit = unit_of(headline)
        dominant, text = _verdict(finest["seed_spread"], rows[-2]["observables"][headline]["error"],
                                  richardson[headline]["remaining_error"], noise_of[headline], len(seeds),
                                  headline, headline, unit)
        warnings.append(text)
    warnings += _run_warnings(grouped)
    result = {"schema_version": 1, "scene_kind": kind, "block": block, "headline": headline, "levels": rows,
              "richardson": richardson, "dominant_error": dominant, "work_precision_plot": None,
              "warnings": warnings}
    return KindStudyResult.model_validate(result).model_dump(mode="json")


#: a block observable's unit by the end of its name (the first that matches); none: dimensionless
UNIT_SUFFIXES = (("_kg_m3", "kg/m^3"), ("_kg_s", "kg/s"), ("_n_m", "N m"), ("_m_s2", "m/s^2"), ("_m_s", "m/s"),
                 ("_deg", "deg"), ("_rpm", "rpm"), ("_kg", "kg"), ("_n", "N"), ("_m", "m"), ("_s", "s"))


def unit_of(name: str) -> str:
    """The unit of a block field by its name's suffix (`mass_flow_kg_s`: kg/s); "" if none."""
    return next((unit for suffix, unit in UNIT_SUFFIXES if name.endswith(suffix)), "")


#: The stop at rest should move L by less than this fraction of the seed spread (docs/accuracy.md).
STOP_BOUND_OF_SPREAD = 0.1


def _peak(summary: dict, key: str) -> float | None:
    return _finite(((summary.get("peaks") or {}).get(key) or {}).get("value_m_s"))


def _stop_estimates(study: StudyRequest, grouped: dict, references: list) -> dict | None:
    """estimates.stop_at_rest: the reference run against its stopped twin (same level, seed)."""
    if not needs_stop_reference(study):
        return None
    if len(references) != 1:
        return {"stop_at_rest": None, "note": f"{len(references)} reference runs to end_time_s "
                "(run.stop_at_rest false) instead of one: the stop's effect is not measured"}
    fraction, seed, full = references[0]
    stopped = grouped.get(fraction, {}).get(seed)
    if stopped is None:
        raise ValueError(f"the reference run (level {fraction:g}, seed {seed}) has no stopped twin")
    a, b = stopped["runout"], full["runout"]
    effect = {"method": (f"level t_c*{fraction:g}, seed {seed}: the stopped run against the same run "
                         "to end_time_s (run.stop_at_rest false); both take the same steps up to the "
                         "stop, so |difference| is the deposit's change after the stop"),
              "dt_fraction_of_tc": fraction, "seed": seed,
              "stop_reason": a.get("stop_reason"), "stopped_at_s": a.get("stopped_at_s"),
              "end_time_s": b.get("stopped_at_s"),
              "runout_m": abs(float(a["final_m"]) - float(b["final_m"])),
              "rest_criterion": study.run.rest.model_dump(mode="json")}
    if a.get("front_final_m") is not None and b.get("front_final_m") is not None:
        effect["front_m"] = abs(float(a["front_final_m"]) - float(b["front_final_m"]))
    for key in ("vy", "vz"):
        pa, pb = _peak(stopped, key), _peak(full, key)
        if pa is not None and pb is not None:
            effect[f"peak_{key}_m_s"] = abs(pa - pb)
    steps_a = (stopped.get("numerics") or {}).get("collapse_steps")
    steps_b = (full.get("numerics") or {}).get("collapse_steps")
    if steps_a is not None and steps_b:
        effect["collapse_steps_saved_fraction"] = 1.0 - steps_a / steps_b
    return {"stop_at_rest": effect}


def _stop_warnings(estimates: dict | None, finest: dict) -> list[str]:
    """A warning when the stop moved L by more than STOP_BOUND_OF_SPREAD of the seed spread."""
    effect = (estimates or {}).get("stop_at_rest")
    spread = finest.get("runout_seed_spread_m")
    if effect is None or spread is None or effect["runout_m"] <= STOP_BOUND_OF_SPREAD * spread:
        return []
    return [f"stop at rest: L changed by {effect['runout_m']:.3g} m after the stop, more than "
            f"{STOP_BOUND_OF_SPREAD:g} of the seed spread ({spread:.3g} m); tighten run.rest "
            "(a lower kinetic_energy_ratio or runout_tolerance_ratio, a longer window_s)"]


def _run_warnings(grouped: dict[float, dict[int, dict]]) -> list[str]:
    """The level runs' own warnings, each naming its level and seed."""
    return [f"level t_c*{fraction:g}, seed {seed}: {w}"
            for fraction, by_seed in grouped.items() for seed, summary in by_seed.items()
            for w in summary.get("warnings", [])]


# --- using a finished study for the accuracy block of ordinary runs -------------------------


def scene_fingerprint(request) -> str:
    """What makes two requests the same physical question, whatever dt and seed they use.

    The scene, the collapse time, the settling protocol and the run-out's mass fraction;
    a study's level runs share it with any simulation of that scene.
    """
    import hashlib

    scene = request.scene.model_dump(mode="json")
    scene["material"].pop("card", None)  # a material card's record is informational (service.materials)
    key = {"scene": scene,
           "end_time_s": request.run.end_time_s,
           "settling": request.run.settling.model_dump(mode="json"),
           "mass_fraction": request.observables.runout.mass_fraction}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def study_error_estimates(study_result: dict, dt_s: float, label: str,
                          rest: dict | None = None) -> dict[str, dict]:
    """Error estimates for a run at dt_s from a study of the same scene: {} if no level matches.

    "study": the level's time-step error against the study's finest level (mean over the
    study's seeds), or for the finest level itself the Richardson remaining error when the
    study could determine one. "seed_spread": the sample std of the study's seeds at that
    level. "stop_at_rest": what the study's stop at rest changed (estimates.stop_at_rest),
    when its run.rest equals `rest` (the run's; None: not compared). Only what the study
    measured is reported.
    """
    levels = study_result.get("levels") or []
    match = [row for row in levels if math.isclose(row["dt_s"], dt_s, rel_tol=1e-9)]
    if not match:
        return {}
    row = match[0]
    n_seeds = len(row.get("seeds") or [])
    out: dict[str, dict] = {}
    finest = row is levels[-1]
    richardson = (study_result.get("richardson") or {}).get("runout_m") or {}
    error = richardson.get("remaining_error") if finest else row.get("runout_error_m")
    if error is not None:
        how = ("Richardson estimate of the remaining error at the finest level" if finest else
               f"|mean L at dt_fraction_of_tc={row['dt_fraction_of_tc']:g} - mean L at the finest level "
               f"({levels[-1]['dt_fraction_of_tc']:g})| over {n_seeds} seed(s)")
        est = {"method": f"{label}: {how}", "runout_m": float(error)}
        if not finest:
            for key, src in (("peak_vy_m_s", "peak_vy_error_m_s"), ("peak_vz_m_s", "peak_vz_error_m_s")):
                if row.get(src) is not None:
                    est[key] = float(row[src])
        out["study"] = est
    stop = (study_result.get("estimates") or {}).get("stop_at_rest")
    if stop is not None and (rest is None or stop.get("rest_criterion") == rest):
        est = {"method": f"{label}: {stop['method']}", "runout_m": float(stop["runout_m"])}
        for key in ("peak_vy_m_s", "peak_vz_m_s"):
            if stop.get(key) is not None:
                est[key] = float(stop[key])
        out["stop_at_rest"] = est
    if row.get("runout_seed_spread_m") is not None and n_seeds >= 2:
        est = {"method": f"{label}: sample standard deviation over its {n_seeds} seeds at this dt",
               "runout_m": float(row["runout_seed_spread_m"]), "seeds": n_seeds}
        for key, src in (("peak_vy_m_s", "peak_vy_seed_spread_m_s"), ("peak_vz_m_s", "peak_vz_seed_spread_m_s")):
            if row.get(src) is not None:
                est[key] = float(row[src])
        out["seed_spread"] = est
    return out
