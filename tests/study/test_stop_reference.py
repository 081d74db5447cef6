"""The study's stop-at-rest estimate: one reference run to end_time_s against its stopped twin."""

from __future__ import annotations

import pytest

from api_schemas import StudyResult
from runout.study import STOP_BOUND_OF_SPREAD, assemble_study, level_requests, study_error_estimates

from .conftest import fake_summary

LEVELS = [0.1, 0.02]
SEEDS = (1, 2, 3)


def summary(fraction, runout_m, *, stop_at_rest=True, stopped_at_s=1.3, collapse_steps=1000, vy=0.5):
    s = fake_summary(fraction, runout_m, vy)
    s["runout"].update(stop_reason="at_rest" if stop_at_rest else "end_time", stopped_at_s=stopped_at_s,
                       front_final_m=runout_m - 0.02, rest_criterion={"stop_at_rest": stop_at_rest})
    s["numerics"]["collapse_steps"] = collapse_steps
    return s


def runs(reference_runout_m=0.4003):
    out = [(f, s, summary(f, 0.40 + 0.01 * s)) for f in LEVELS for s in SEEDS]
    full = summary(0.1, reference_runout_m + 0.01, stop_at_rest=False, stopped_at_s=2.5, collapse_steps=2500,
                   vy=0.52)
    return out + [(0.1, 1, full)]


def test_the_reference_run_is_the_coarsest_first_seed_to_end_time(make_study):
    jobs = level_requests(make_study(LEVELS, seeds=SEEDS))
    assert len(jobs) == len(LEVELS) * len(SEEDS) + 1
    fraction, seed, request = jobs[-1]
    assert (fraction, seed) == (0.1, 1) and request.run.stop_at_rest is False
    assert request.scene == jobs[0][2].scene and request.run.end_time_s == 2.5
    short = make_study(LEVELS, seeds=SEEDS, run={**make_study(LEVELS).run.model_dump(), "end_time_s": 0.15,
                                                  "output_interval_s": 0.05})
    assert len(level_requests(short)) == len(LEVELS) * len(SEEDS)  # it cannot stop: no reference


def test_the_stop_effect_is_the_pairs_difference_and_stays_out_of_the_table(make_study):
    study = make_study(LEVELS, seeds=SEEDS)
    result = assemble_study(study, runs())
    StudyResult.model_validate(result)
    effect = result["estimates"]["stop_at_rest"]
    assert effect["runout_m"] == pytest.approx(0.0003)
    assert effect["peak_vy_m_s"] == pytest.approx(0.02)
    assert effect["collapse_steps_saved_fraction"] == pytest.approx(0.6)
    assert (effect["dt_fraction_of_tc"], effect["seed"], effect["stopped_at_s"], effect["end_time_s"]) == \
        (0.1, 1, 1.3, 2.5)
    assert effect["rest_criterion"] == study.run.rest.model_dump(mode="json")
    assert result["levels"][0]["runout_by_seed_m"] == pytest.approx([0.41, 0.42, 0.43])  # no reference in it
    assert result["levels"][0]["stopped_at_s"] == pytest.approx(1.3)
    assert not any(w.startswith("stop at rest") for w in result["warnings"])
    # later runs of the scene get it as accuracy.estimates.stop_at_rest (same run.rest only)
    rest = study.run.rest.model_dump(mode="json")
    est = study_error_estimates(result, result["levels"][0]["dt_s"], "study x", rest)
    assert est["stop_at_rest"]["runout_m"] == pytest.approx(0.0003)
    assert "stop_at_rest" not in study_error_estimates(result, result["levels"][0]["dt_s"], "study x",
                                                       {**rest, "window_s": 0.5})


def test_a_stop_that_moves_runout_beyond_the_bound_is_a_warning(make_study):
    spread = 0.01  # sample std of 0.41, 0.42, 0.43
    result = assemble_study(make_study(LEVELS, seeds=SEEDS), runs(0.40 + 2 * STOP_BOUND_OF_SPREAD * spread))
    assert any(w.startswith("stop at rest: L changed by") for w in result["warnings"])


def test_without_a_reference_the_estimate_is_missing_with_a_note(make_study):
    result = assemble_study(make_study(LEVELS, seeds=SEEDS), runs()[:-1])
    assert result["estimates"]["stop_at_rest"] is None and "reference" in result["estimates"]["note"]
    body = make_study(LEVELS, seeds=SEEDS).as_json()
    body["run"]["stop_at_rest"] = False
    no_stop = type(make_study(LEVELS)).model_validate(body)
    assert assemble_study(no_stop, [(f, s, summary(f, 0.4, stop_at_rest=False)) for f in LEVELS
                                    for s in SEEDS])["estimates"] is None


def test_a_real_study_measures_its_stop(tmp_path):
    """A tiny scene that comes to rest well before end_time_s: the pair differs by far less
    than the bound, and its full run is not part of any level."""
    import json

    from api_schemas import StudyRequest
    from runout.study_runner import run_study_locally

    from ..runout.scenes import tiny

    body = tiny(outputs=["runout", "peaks"], levels_dt_fraction_of_tc=[0.1, 0.05], seeds=[1, 2])
    body["run"]["end_time_s"] = 1.5  # it rests at about 0.6 s (rolling resistance on)
    result = run_study_locally(StudyRequest.model_validate(body), tmp_path)
    effect = result["estimates"]["stop_at_rest"]
    assert effect["stop_reason"] == "at_rest" and effect["stopped_at_s"] < 1.0 and effect["end_time_s"] >= 1.5
    assert effect["runout_m"] <= 1e-3 and effect["collapse_steps_saved_fraction"] > 0.3
    assert all(row["stopped_at_s"] < 1.0 and len(row["runout_by_seed_m"]) == 2 for row in result["levels"])
    assert json.loads((tmp_path / "study.json").read_text())["estimates"] == result["estimates"]
