"""level_requests: one ordinary, valid SimulationRequest per (level, seed)."""

from __future__ import annotations

from api_schemas import SimulationRequest
from runout.study import level_requests


def test_one_request_per_level_and_seed_coarse_to_fine(make_study):
    study = make_study([0.01, 0.1, 0.05], seeds=(7, 3))
    jobs = level_requests(study)
    # the levels x seeds, then the reference run to end_time_s for the stop at rest
    assert [(f, s) for f, s, _ in jobs] == [(0.1, 7), (0.1, 3), (0.05, 7), (0.05, 3), (0.01, 7), (0.01, 3),
                                            (0.1, 7)]
    assert [r.run.stop_at_rest for _, _, r in jobs] == [True] * 6 + [False]
    for fraction, seed, request in jobs:
        assert isinstance(request, SimulationRequest)
        assert request.run.dt_fraction_of_tc == fraction and request.run.dt_s is None
        assert request.run.seed == seed and request.run.seeds == []
        assert {"runout", "peaks"} <= set(request.outputs)
        assert request.scene == study.scene


def test_default_ladder_and_run_seeds(make_study):
    study = make_study([0.1, 0.05, 0.02, 0.01], seeds=(1,))
    body = study.as_json()
    del body["levels_dt_fraction_of_tc"], body["seeds"]
    body["run"]["seeds"] = [4, 5]
    study = type(study).model_validate(body)
    jobs = level_requests(study)
    assert sorted({f for f, _, _ in jobs}, reverse=True) == [0.1, 0.05, 0.02, 0.01]
    assert [s for f, s, r in jobs if f == 0.1 and r.run.stop_at_rest] == [1, 4, 5]
    assert all(r.run.seeds == [] for _, _, r in jobs)


def test_trajectory_and_profile_settings_are_dropped_not_refused(make_study):
    study = make_study([0.05, 0.02], outputs=["runout", "profiles", "particles"],
                       observables={"profiles": {"bin_width_m": 0.02}})
    body = study.as_json()
    body["run"]["trajectory_interval_s"] = 0.1
    study = type(study).model_validate(body)
    for _, _, request in level_requests(study):
        assert "particles" not in request.outputs and request.run.trajectory_interval_s is None
        assert request.observables.profiles is None
