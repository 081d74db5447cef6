"""Studies of a scene kind (issue 27 §1): the ladder over every observable of the kind's
block. On synthetic summaries with value(dt) = value* + C dt exactly the order, errors and
Richardson estimate are the closed form's; a real tiny silo study writes its files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from api_schemas.study import KindStudyResult, StudyRequest
from runout.study import assemble_study, level_requests
from runout.study_runner import run_study_locally

from .conftest import T_C_S

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_kind_request  # noqa: E402

LEVELS = [0.08, 0.04, 0.02]
W_STAR, C_W = 1.5, 400.0  # kg/s and kg/s^2: W = W* + C dt, first order


def silo_study(levels=LEVELS, seeds=(1, 2)) -> StudyRequest:
    body = tiny_kind_request("hopper_discharge", end_time_s=0.4)
    body.update(levels_dt_fraction_of_tc=list(levels), seeds=list(seeds))
    return StudyRequest.model_validate(body)


def summary(fraction: float, offset: float) -> dict:
    w = W_STAR + C_W * fraction * T_C_S + offset
    return {"numerics": {"dt_s": fraction * T_C_S, "steps": 1000, "stopped_at_s": 0.3},
            "cost": {"wall_time_s": 1.0 / fraction, "compile_time_s": 0.0, "particle_steps": 200_000},
            "discharge": {"mass_flow_kg_s": w, "residual_mass_kg": 0.01, "shape": "flat", "time_s": [0.0]},
            "warnings": []}


def test_a_kinds_level_runs_compute_only_its_block():
    requests = level_requests(silo_study())
    assert [(f, s) for f, s, _ in requests] == [(f, s) for f in LEVELS for s in (1, 2)]  # no stop reference
    assert all(r.outputs == [] and r.run.dt_fraction_of_tc == f and not r.run.seeds for f, _, r in requests)


def test_the_ladder_of_a_kind_recovers_first_order_and_the_extrapolated_value():
    offsets = {1: 1e-4, 2: -1e-4}
    result = assemble_study(silo_study(), [(f, s, summary(f, offsets[s])) for f in LEVELS for s in (1, 2)])
    KindStudyResult.model_validate(result)
    assert result["scene_kind"] == "hopper_discharge" and result["headline"] == "mass_flow_kg_s"
    est = result["richardson"]["mass_flow_kg_s"]
    assert est["observed_order"] == pytest.approx(1.0, abs=1e-9)
    assert est["remaining_error"] == pytest.approx(C_W * 0.02 * T_C_S, rel=1e-8)
    assert est["extrapolated_value"] == pytest.approx(W_STAR, abs=1e-12)
    coarse = result["levels"][0]["observables"]["mass_flow_kg_s"]
    assert coarse["error"] == pytest.approx(C_W * (0.08 - 0.02) * T_C_S, rel=1e-9)
    assert coarse["seed_spread"] == pytest.approx(np.std([1e-4, -1e-4], ddof=1))
    assert result["levels"][-1]["observables"]["mass_flow_kg_s"]["error"] is None
    # the remaining error 0.008 kg/s against a spread of 1.4e-4 kg/s: the time step dominates
    assert result["dominant_error"] == "time_step" and "mass_flow_kg_s" in result["warnings"][0]
    assert "shape" not in result["levels"][0]["observables"]  # numbers only


def test_a_tiny_silo_study_writes_its_files(tmp_path):
    result = run_study_locally(silo_study(levels=[0.04, 0.02], seeds=(1,)), tmp_path)
    on_disk = KindStudyResult.model_validate(json.loads((tmp_path / "study.json").read_text()))
    assert on_disk.work_precision_plot == "work_precision.png" and (tmp_path / "work_precision.png").stat().st_size
    assert result["levels"][0]["observables"]["mass_flow_kg_s"]["value"] > 0.0
    with h5py.File(tmp_path / "study.h5") as f:
        assert f["observables/mass_flow_kg_s/value"].shape == (2,)
        assert f["observables/mass_flow_kg_s/value"].attrs["units"] == "kg/s"
        assert f["levels/dt_s"].shape == (2,)
