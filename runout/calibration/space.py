"""The parameter space of a calibration: the prior's unit cube and the measured components.

Every parameter maps to [0, 1] (linearly, or linearly in its logarithm for `scale: log`);
the prior is uniform on that cube. A measurement is one component (a scalar) or, for
`final_profile`, one component per measured y. `observed(run, components)` reads a run's
values of the components (NaN where the run lacks one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from api_schemas.calibration import CalibrationRequest, integer_paths
from api_schemas.paths import with_values
from api_schemas.request import SimulationRequest

from .observables import profile_at


def to_unit(spec: CalibrationRequest, values: dict[str, float]) -> np.ndarray:
    out = []
    for p in spec.parameters:
        v = float(values[p.path])
        if p.scale == "log":
            out.append((math.log(v) - math.log(p.min)) / (math.log(p.max) - math.log(p.min)))
        else:
            out.append((v - p.min) / (p.max - p.min))
    return np.array(out)


def from_unit(spec: CalibrationRequest, u) -> dict[str, float]:
    """Parameter values at unit-cube coordinates `u`; an integer field gets an integer."""
    integers = integer_paths(spec)
    out = {}
    for p, x in zip(spec.parameters, np.asarray(u, dtype=float)):
        x = min(max(float(x), 0.0), 1.0)
        if p.scale == "log":
            v = math.exp(math.log(p.min) + x * (math.log(p.max) - math.log(p.min)))
        else:
            v = p.min + x * (p.max - p.min)
        if p.path in integers:
            v = float(min(max(round(v), math.ceil(p.min)), math.floor(p.max)))
        out[p.path] = float(v)
    return out


def run_request(spec: CalibrationRequest, values: dict[str, float], seed: int) -> SimulationRequest:
    """The forward run: the scene with the parameter values and one seed; profiles computed
    when a measurement needs them; no fields, trajectories or peaks (they only cost time)."""
    body = with_values(spec.scene.as_json(), values, integer_paths(spec))
    outputs = ["runout"]
    if any(m.observable in ("deposit_height_at_back_wall_m", "final_profile") for m in spec.measurements):
        outputs.append("profiles")
    body["outputs"] = outputs
    observables = body.get("observables") or {}
    observables.pop("fields", None)
    if "profiles" not in outputs:
        observables.pop("profiles", None)
    body["observables"] = observables
    run = body["run"]
    run.pop("trajectory_interval_s", None)
    run["seed"] = int(seed)
    run["seeds"] = []
    return SimulationRequest.model_validate(body)


@dataclass(frozen=True)
class Component:
    """One measured number: a scalar measurement, or one point of a measured profile."""

    name: str
    measurement: int
    observable: str
    value: float
    sigma: float
    y_m: float | None = None


def components(spec: CalibrationRequest) -> list[Component]:
    out = []
    for i, m in enumerate(spec.measurements):
        if m.observable == "final_profile":
            out += [Component(f"final_profile@{y:g}", i, m.observable, float(h), float(m.sigma), float(y))
                    for y, h in zip(m.y_m, m.height_m)]
        else:
            out.append(Component(m.observable, i, m.observable, float(m.value), float(m.sigma)))
    return out


def observed(run: dict, comps: list[Component]) -> np.ndarray:
    """The run's value of every component; NaN for a failed run or a missing observable."""
    obs = run.get("observables") or {}
    out = np.full(len(comps), np.nan)
    profile = None
    for j, c in enumerate(comps):
        if c.observable == "final_profile":
            if profile is None:
                profile = profile_at(obs.get("final_profile"), [k.y_m for k in comps
                                                                if k.observable == "final_profile"]) or []
            k = sum(1 for k in comps[:j] if k.observable == "final_profile")
            if k < len(profile):
                out[j] = profile[k]
        elif obs.get(c.observable) is not None:
            out[j] = float(obs[c.observable])
    return out
