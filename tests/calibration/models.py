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
