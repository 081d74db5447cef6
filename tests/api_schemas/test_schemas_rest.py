"""run.stop_at_rest and run.rest: defaults (the engine's), old bodies, refusals, the result fields."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from api_schemas import RunResult, SimulationRequest
from engine.rest import RestCriterion

from test_schemas_result import RESULT


def test_an_old_body_validates_and_stops_at_rest_with_the_engine_defaults(body):
    run = SimulationRequest.model_validate(body).run
    assert run.stop_at_rest is True
    engine = {f.name: f.default for f in dataclasses.fields(RestCriterion) if f.name != "mass_fraction"}
    assert run.rest.model_dump() == engine


def test_rest_parameters_are_bounded_and_ordered(body, error_locs):
    body["run"]["rest"] = {"window_s": 0.1, "check_interval_s": 0.2}
    errors = error_locs(SimulationRequest, body)
    assert ("run", "rest", "check_interval_s") in errors
    body["run"]["rest"] = {"kinetic_energy_ratio": 0.0}
    assert ("run", "rest", "kinetic_energy_ratio") in error_locs(SimulationRequest, body)
    body["run"]["rest"] = {"window": 0.3}  # a typo is refused, not defaulted
    assert ("run", "rest", "window") in error_locs(SimulationRequest, body)


def test_the_result_declares_the_stop():
    result = copy.deepcopy(RESULT)
    result["runout"].update(stop_reason="at_rest", stopped_at_s=1.31, rest_criterion={
        "stop_at_rest": True, "kinetic_energy_ratio": 1e-3, "runout_tolerance_ratio": 0.05,
        "runout_tolerance_m": 1e-3, "window_s": 0.2, "min_time_factor": 3.0, "min_time_s": 0.41,
        "check_interval_s": 0.01, "met": True, "first_met_at_s": 1.31, "checked_at_s": 1.31,
        "window_covered_s": 0.2, "max_kinetic_energy_ratio": 4e-4, "kinetic_energy_ratio_at_check": 1e-5,
        "bulk_mass_fraction": 0.93, "runout_change_m": 2e-4, "front_change_m": 0.0})
    result["accuracy"]["estimates"]["stop_at_rest"] = {"method": "study", "runout_m": 1e-4}
    RunResult.model_validate(result)
    result["runout"]["stop_reason"] = "tired"
    with pytest.raises(ValueError):
        RunResult.model_validate(result)
    RunResult.model_validate(RESULT)  # results written before the stop existed still validate
