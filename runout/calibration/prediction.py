"""A prediction with the calibration's uncertainty (pure: plan the runs, assemble the answer).

The target scene, of any kind (the designer's `equipment` included), runs at
`posterior_samples` draws of the calibration's posterior
(picked from calibration.json's `posterior_samples` with `design_seed`), each at
`seeds_per_sample` seeds. For every quantity y_sk (draw s, seed k) the variance of one run
at a random posterior draw splits into

- the seed part W = mean over draws of the within-draw sample variance, and
- the parameter part max(B - W / K, 0), B the sample variance of the draws' means (one-way
  random-effects ANOVA: the means carry W / K of seed noise).

The parameter part is attributed to the parameters by a linear least-squares fit of the
draws' means on the parameters (in the prior's scale): parameter j's share is
beta_j^2 var(x_j) over the sum of those terms (first-order, ignoring their covariance).
The quantities: the column's PREDICTED, or every numeric scalar of a kind's block by its
flat name (`planes.outlet.mass_flow_kg_s`, `angle_of_repose_deg`) and the fill's bulk
density, each with the unit its name ends in.
"""

from __future__ import annotations

import math

import numpy as np

from api_schemas.calibration import PredictionRequest, PredictionResult
from api_schemas.paths import PathError, resolve_numeric, with_values
from api_schemas.request import SimulationRequest

from .observables import PREDICTED, unit_of

Z95 = 1.959963984540054

METHOD = ("target scene run at posterior draws x seeds; variance of one run split into a seed part "
          "(within draws) and a parameter part (between draws less the seed noise of their means); "
          "intervals mean +- 1.96 sd (runout.calibration.prediction)")


def prediction_items(calibration: dict, request: PredictionRequest) -> list[dict]:
    samples = calibration["posterior_samples"]
    paths = [p["path"] for p in calibration["parameters"]]
    rng = np.random.default_rng(request.design_seed)
    picks = rng.choice(len(samples), size=min(request.posterior_samples, len(samples)), replace=False)
    items = []
    for s, pick in enumerate(picks):
        values = dict(zip(paths, (float(v) for v in samples[int(pick)])))
        for _ in range(request.seeds_per_sample):
            index = len(items)
            items.append({"index": index, "sample": s, "values": values, "seed": request.first_seed + index})
    return items


def prediction_request(request: PredictionRequest, item: dict) -> SimulationRequest:
    """The target at one draw and seed; nothing stored. A column computes run-out, profiles
    and peaks; a bench-test kind (the designer's equipment included) its own block."""
    integers = frozenset(p for p in item["values"] if resolve_numeric(request.scene, p).integer)
    body = with_values(request.scene.as_json(), item["values"], integers)
    observables = body.get("observables") or {}
    if request.scene.is_column:
        body["outputs"] = ["runout", "profiles", "peaks"]
    else:
        body["outputs"] = []
        observables.pop("fields", None)
        observables.pop("profiles", None)
    body["observables"] = observables
    run = body["run"]
    run.pop("trajectory_interval_s", None)
    run.pop("companion_run", None)
    run["seed"] = int(item["seed"])
    run["seeds"] = []
    return SimulationRequest.model_validate(body)


def check_paths(calibration: dict, request: PredictionRequest) -> list[str]:
    """Why the target scene cannot take each of the calibration's parameters (empty: it can)."""
    problems = []
    for p in calibration["parameters"]:
        try:
            resolve_numeric(request.scene, p["path"])
        except PathError as exc:
            problems.append(str(exc))
    return problems


def _transform(parameter: dict, value: float) -> float:
    return math.log(value) if parameter["scale"] == "log" else value


def assemble_prediction(calibration: dict, request: PredictionRequest, runs: list[dict]) -> dict:
    params = calibration["parameters"]
    warnings: list[str] = []
    failed = [r for r in runs if r.get("error")]
    if failed:
        warnings.append(f"{len(failed)} of {len(runs)} runs failed and were left out")
    good = [r for r in runs if not r.get("error")]
    samples = sorted({r["sample"] for r in good})
    quantities = []
    names = list(PREDICTED) if request.scene.is_column else list(dict.fromkeys(
        name for r in good for name, value in (r.get("quantities") or {}).items() if value is not None))
    for name in names:
        unit = unit_of(name)
        by_sample = {s: [r["quantities"][name] for r in good if r["sample"] == s
                         and r["quantities"].get(name) is not None] for s in samples}
        by_sample = {s: v for s, v in by_sample.items() if v}
        if len(by_sample) < 2:
            continue
        q = _split(name, unit, by_sample, good, params)
        quantities.append(q)
    if request.seeds_per_sample < 2:
        warnings.append("one seed per draw: the seed scatter is not separated from the parameter "
                        "uncertainty (sd_seed is null, sd_parameters holds both)")
    result = {"calibration_parameters": params, "quantities": quantities,
              "runs": [{k: r.get(k) for k in ("index", "sample", "values", "seed", "quantities", "error",
                                               "wall_time_s")} for r in runs],
              "method": METHOD, "warnings": warnings}
    return PredictionResult.model_validate(result).model_dump(mode="json")


def _split(name: str, unit: str, by_sample: dict[int, list[float]], runs: list[dict], params: list[dict]) -> dict:
    means = np.array([np.mean(v) for v in by_sample.values()])
    k = np.mean([len(v) for v in by_sample.values()])
    within = [np.var(v, ddof=1) for v in by_sample.values() if len(v) >= 2]
    w = float(np.mean(within)) if within else None
    b = float(np.var(means, ddof=1))
    var_param = max(b - (w or 0.0) / k, 0.0)
    var_total = var_param + (w or 0.0)
    mean = float(np.mean([x for v in by_sample.values() for x in v]))
    sd_total, sd_param = math.sqrt(var_total), math.sqrt(var_param)
    share = var_param / var_total if var_total > 0 else 0.0
    by_parameter = {}
    if len(means) > len(params) + 1 and var_param > 0:
        values = {r["sample"]: r["values"] for r in runs}
        x = np.array([[_transform(p, values[s][p["path"]]) for p in params] for s in by_sample])
        design = np.column_stack([np.ones(len(x)), x])
        beta = np.linalg.lstsq(design, means, rcond=None)[0][1:]
        terms = beta ** 2 * np.var(x, axis=0, ddof=1)
        if terms.sum() > 0:
            by_parameter = {p["path"]: float(t / terms.sum()) for p, t in zip(params, terms)}
    digits = 3 if unit == "m" else 2
    lo, hi = mean - Z95 * sd_total, mean + Z95 * sd_total
    sentence = f"{name}: {mean:.{digits}f} {unit}, 95 % between {lo:.{digits}f} and {hi:.{digits}f} {unit}; "
    sentence += f"{share:.0%} of the variance from the parameters"
    if by_parameter:
        sentence += f" (most of it from {max(by_parameter, key=by_parameter.get)})"
    sentence += f", {1 - share:.0%} from the seed scatter"
    return {"name": name, "unit": unit, "mean": mean, "sd_total": sd_total, "sd_parameters": sd_param,
            "sd_seed": math.sqrt(w) if w is not None else None, "interval_95": [lo, hi],
            "interval_95_mean": [mean - Z95 * sd_param, mean + Z95 * sd_param], "parameter_share": share,
            "by_parameter": by_parameter, "sentence": sentence}
