"""Studies: the ladder request (a scene file plus two keys) and the study.json table."""

from __future__ import annotations

import copy

import pytest

from api_schemas import StudyRequest, StudyResult, get_preset


@pytest.fixture
def scene() -> dict:
    return get_preset("paper-mono-a1.1").as_json()


def test_any_scene_file_is_a_study_with_defaults(scene):
    study = StudyRequest.model_validate(scene)
    assert study.levels_dt_fraction_of_tc == [0.1, 0.05, 0.02, 0.01]
    assert study.study_seeds() == [1]
    scene["run"]["seeds"] = [5, 6]
    assert StudyRequest.model_validate(scene).study_seeds() == [1, 5, 6]


def test_levels_sorted_coarse_to_fine_and_distinct(scene, error_locs):
    scene["levels_dt_fraction_of_tc"] = [0.01, 0.1, 0.05]
    assert StudyRequest.model_validate(scene).levels_dt_fraction_of_tc == [0.1, 0.05, 0.01]
    scene["levels_dt_fraction_of_tc"] = [0.01, 0.1, 0.01]
    assert error_locs(StudyRequest, scene)[("levels_dt_fraction_of_tc", 2)]["type"] == "duplicate"
    scene["levels_dt_fraction_of_tc"] = [0.1]
    assert error_locs(StudyRequest, scene)[("levels_dt_fraction_of_tc",)]["type"] == "too_short"
    scene["levels_dt_fraction_of_tc"] = [0.1, 0.0]
    assert ("levels_dt_fraction_of_tc", 1) in error_locs(StudyRequest, scene)


def test_study_refuses_what_it_replaces(scene, error_locs):
    data = copy.deepcopy(scene)
    del data["run"]["dt_fraction_of_tc"]
    data["run"]["dt_s"] = 1e-5
    data["run"]["companion_run"] = True
    assert set(error_locs(StudyRequest, data)) == {("run", "dt_s"), ("run", "companion_run")}
    scene["seeds"] = [1, 2, 2]
    assert ("seeds", 2) in error_locs(StudyRequest, scene)
    scene["seeds"] = [1, 2]
    scene["run"]["seeds"] = [3]
    assert error_locs(StudyRequest, scene)[("seeds",)]["type"] == "mutually_exclusive"


def test_study_request_keeps_simulation_checks(scene, error_locs):
    scene["scene"]["particles"]["count"] = 5000
    scene["bogus"] = 1
    assert set(error_locs(StudyRequest, scene)) == {("bogus",), ("scene", "particles", "count")}


def _level(fraction: float, runout_m: float, error_m: float | None) -> dict:
    return {"dt_fraction_of_tc": fraction, "dt_s": fraction * 1.438e-3, "steps": int(100 / fraction),
            "particle_steps": int(5e4 / fraction), "wall_time_s": 0.1 / fraction, "seeds": [1, 2],
            "runout_m": runout_m, "runout_by_seed_m": [runout_m - 0.01, runout_m + 0.01],
            "runout_error_m": error_m, "runout_seed_spread_m": 0.014}


STUDY = {
    "levels": [_level(0.1, 0.40, 0.01), _level(0.05, 0.392, 0.002), _level(0.02, 0.39, None)],
    "richardson": {"runout_m": {"observed_order": 1.9, "remaining_error": 0.0005, "extrapolated_value": 0.3895}},
    "dominant_error": "seed",
    "work_precision_plot": "work_precision.png",
}


def test_study_result_validates():
    result = StudyResult.model_validate(STUDY)
    assert [level.runout_error_m for level in result.levels] == [0.01, 0.002, None]
    assert result.richardson.peak_vy_m_s is None and result.dominant_error == "seed"


def test_study_result_levels_coarse_to_fine():
    data = copy.deepcopy(STUDY)
    data["levels"].reverse()
    with pytest.raises(ValueError, match="coarse to fine"):
        StudyResult.model_validate(data)


def test_study_result_strict():
    data = copy.deepcopy(STUDY)
    data["levels"][0]["runout_by_seed_m"].append(0.4)
    with pytest.raises(ValueError, match="one value per seed"):
        StudyResult.model_validate(data)
    data = copy.deepcopy(STUDY)
    data["dominant_error"] = "packing"
    with pytest.raises(ValueError):
        StudyResult.model_validate(data)
