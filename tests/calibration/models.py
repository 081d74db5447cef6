"""Cheap analytic forward models injected in place of DEM runs, with their exact posteriors."""

from __future__ import annotations

import copy

import numpy as np

from api_schemas.calibration import CalibrationRequest
from tests.runout.scenes import tiny

MU_R = "scene.contact.rolling.friction"
MU_T = "scene.contact.tangential.friction"


def spec(parameters, measurements, max_runs=30, **extra) -> CalibrationRequest:
    body = {"scene": tiny(), "parameters": parameters, "measurements": measurements,
            "budget": {"max_runs": max_runs, **extra.pop("budget", {})}, **extra}
    return CalibrationRequest.model_validate(copy.deepcopy(body))


def evaluator(model, scatter: dict[str, float]):
    """evaluate(items) for run_calibration: model(values) -> {observable: value}, plus
    Gaussian seed scatter from the item's seed (so replicate seeds differ)."""

    def evaluate(items):
        out = []
        for item in items:
            rng = np.random.default_rng(item["seed"])
            clean = model(item["values"])
            out.append({**item, "observables": {k: v + scatter[k] * rng.standard_normal()
                                                for k, v in clean.items()}})
        return out

    return evaluate


def exact_posterior_1d(model, observable, lo, hi, measured, sigma, scatter, n=20001):
    """Quantiles (2.5, 50, 97.5 %) of the exact posterior of one parameter (uniform prior,
    Gaussian likelihood with variance sigma^2 + scatter^2)."""
    x = np.linspace(lo, hi, n)
    f = np.array([model({MU_R: v})[observable] for v in x])
    p = np.exp(-0.5 * (measured - f) ** 2 / (sigma ** 2 + scatter ** 2))
    cdf = np.cumsum(p) / p.sum()
    return np.interp([0.025, 0.5, 0.975], cdf, x)


def heap_scene() -> dict:
    """A small lifted cylinder (a heap) of the tiny scene's grains: a bench test of another kind."""
    body = tiny()
    body["scene"].pop("channel")
    body["scene"].update(kind="cylinder_lift", cylinder={"radius_m": 0.04})
    body.pop("outputs", None)
    return body


def joint_spec(experiments, parameters, max_runs=60, **extra) -> CalibrationRequest:
    """A spec of experiments: each (name, scene, [(observable, value, sigma)], extra fields)."""
    body = {"experiments": [{"name": name, "scene": scene,
                             "measurements": [{"observable": o, "value": v, "sigma": s} for o, v, s in ms], **more}
                            for name, scene, ms, more in experiments],
            "parameters": parameters, "budget": {"max_runs": max_runs, **extra.pop("budget", {})}, **extra}
    return CalibrationRequest.model_validate(copy.deepcopy(body))


def joint_evaluator(models, scatter: dict[str, float], wall_time_s=None):
    """evaluate(items) of a spec of experiments: models[experiment](values) -> {observable:
    value}, Gaussian seed scatter from the item's seed, and each experiment's wall time
    (wall_time_s[experiment], s) as the run's cost."""

    def evaluate(items):
        out = []
        for item in items:
            e = item.get("experiment", 0)
            rng = np.random.default_rng(item["seed"])
            clean = models[e](item["values"])
            run = {**item, "observables": {k: v + scatter[k] * rng.standard_normal() for k, v in clean.items()}}
            if wall_time_s is not None:
                run["wall_time_s"] = float(wall_time_s[e])
            out.append(run)
        return out

    return evaluate


def exact_marginals(models, measured, noise2, lo=0.0, hi=1.0, n=401):
    """Quantiles (2.5, 50, 97.5 %) of each of two parameters' exact marginal posterior
    (uniform prior on [lo, hi]^2, Gaussian likelihood, product over the models): models[i]
    maps (x, y) grids to the observable measured[i] with total variance noise2[i]."""
    x = np.linspace(lo, hi, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    logp = sum(-0.5 * (m - f(X, Y)) ** 2 / v for f, m, v in zip(models, measured, noise2))
    p = np.exp(logp - logp.max())
    out = []
    for marginal in (p.sum(axis=1), p.sum(axis=0)):
        cdf = np.cumsum(marginal) / marginal.sum()
        out.append(np.interp([0.025, 0.5, 0.975], cdf, x))
    return out


def refusal_of(good: dict):
    """refused(change): the (loc, msg) of each error that CalibrationRequest gives for `good`
    changed by change(body) (a deep copy)."""
    import pytest
    from pydantic import ValidationError

    from api_schemas.calibration import CalibrationRequest

    def refused(change) -> list[tuple[tuple, str]]:
        body = copy.deepcopy(good)
        change(body)
        with pytest.raises(ValidationError) as info:
            CalibrationRequest.model_validate(body)
        return [(tuple(e["loc"]), e["msg"]) for e in info.value.errors(include_url=False)]

    return refused
