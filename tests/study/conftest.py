"""Synthetic run summaries (only the keys a study reads) and a study request builder."""

from __future__ import annotations

import copy

import pytest

from api_schemas import StudyRequest, get_preset

T_C_S = 1.0e-3  # a round collision time, so dt_s = fraction * 1e-3 exactly


def fake_summary(fraction: float, runout_m: float, vy_m_s: float | None = 0.5,
                 vz_m_s: float | None = -0.3, *, wall_s: float = 1.0, compile_s: float = 0.0,
                 steps: int = 1000, particles: int = 10, warnings=()) -> dict:
    peaks = {}
    if vy_m_s is not None:
        peaks = {"vy": {"value_m_s": vy_m_s}, "vz": {"value_m_s": vz_m_s}}
    return {"numerics": {"dt_s": fraction * T_C_S, "steps": steps},
            "cost": {"wall_time_s": wall_s, "compile_time_s": compile_s,
                     "particle_steps": steps * particles},
            "runout": {"final_m": runout_m}, "peaks": peaks, "warnings": list(warnings)}


@pytest.fixture
def make_study():
    def make(levels, seeds=(1,), **changes) -> StudyRequest:
        body = copy.deepcopy(get_preset("paper-mono-a1.1").as_json())
        body["levels_dt_fraction_of_tc"] = list(levels)
        body["seeds"] = list(seeds)
        for key, value in changes.items():
            body[key] = value
        return StudyRequest.model_validate(body)
    return make
