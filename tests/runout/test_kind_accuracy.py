"""A scene kind's error estimates (demand 1: every answer says how accurate it is): run.seeds
gives the seed spread of every observable of the block, run.companion_run its time-step
error, each against runs made alone; without either the note says how to get them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from api_schemas.request import SimulationRequest
from engine.scenes.base import run_scene
from runout.pipeline import run_request
from runout.plan import planned_runs
from runout.scene_pipeline import grains_of, protocol_of, scene_for
from service.families import run_children

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_kind_request  # noqa: E402


def silo(**run) -> SimulationRequest:
    body = tiny_kind_request("hopper_discharge", end_time_s=0.6)
    body["run"].update(run)
    return SimulationRequest.model_validate(body)


def test_seeds_and_a_companion_give_each_observable_its_spread_and_time_step_error(tmp_path):
    summary = run_request(silo(seed=1, seeds=[2], companion_run=True), tmp_path / "both", write_files=False)
    alone = {seed: run_request(silo(seed=seed), tmp_path / str(seed), write_files=False)["discharge"]
             for seed in (1, 2)}
    both = silo(seed=1, seeds=[2], companion_run=True)
    (_, _, fine), (role, seed, twice) = planned_runs(both)[:2]
    assert role == "companion" and seed == 1 and twice.dt_s == 2.0 * fine.dt_s
    coarse = run_scene(scene_for(both.scene, both.run.end_time_s), grains_of(both, twice, 1), protocol_of(both),
                       1).block
    estimates = summary["accuracy"]["estimates"]
    spread = estimates["seed_spread"]
    assert spread["seeds"] == 2 and summary["cost"]["runs"] == 3
    for name in ("mass_flow_kg_s", "residual_mass_kg", "fill_height_m"):
        values = [alone[1][name], alone[2][name]]
        assert spread["observables"][name] == pytest.approx(np.std(values, ddof=1), rel=1e-12, abs=1e-15)
        assert spread["means"][name] == pytest.approx(np.mean(values), rel=1e-12)
        assert summary["discharge"][name] == alone[1][name]  # the answer is the main run's
    for name in ("mass_flow_kg_s", "residual_mass_kg", "time_to_empty_s"):
        assert estimates["time_step"]["observables"][name] == pytest.approx(abs(alone[1][name] - coarse[name]),
                                                                        rel=1e-12, abs=1e-15)
    assert summary["accuracy"]["note"] is None


def test_one_run_says_how_to_get_an_estimate_and_a_kinds_seeds_stay_in_one_job():
    request = silo(seeds=[2, 3])
    assert run_children(request, {"particle_steps": 1, "estimated_wall_time_s": 1.0}) is None
    summary = run_request(silo(), Path("/tmp") / "unused", write_files=False)
    assert summary["accuracy"]["estimates"] is None and "run.seeds" in summary["accuracy"]["note"]
