"""Joint calibrations (issue 28): several experiments of different kinds, analytic forward
models with known posteriors (no DEM)."""

from __future__ import annotations

import numpy as np
import pytest

from api_schemas.calibration import CalibrationResult
from runout.calibration import run_calibration
from tests.runout.scenes import tiny

from .models import MU_R, MU_T, exact_marginals, heap_scene, joint_evaluator, joint_spec

TWO = [{"path": MU_R, "min": 0.0, "max": 1.0}, {"path": MU_T, "min": 0.0, "max": 1.0}]
TRUTH = {MU_R: 0.3, MU_T: 0.5}
SIGMA = {"runout_m": 0.002, "angle_of_repose_deg": 0.4}
SCATTER = {"runout_m": 0.002, "angle_of_repose_deg": 0.4}


def column(v):
    """Run-out depends on the sum of the two frictions: alone, a ridge."""
    return {"runout_m": 0.10 + 0.05 * (v[MU_R] + v[MU_T])}


def heap(v):
    """The heap's angle depends on their difference."""
    return {"angle_of_repose_deg": 30.0 + 10.0 * (v[MU_R] - v[MU_T])}


def _measured(model, observable):
    return model(TRUTH)[observable]


def _calibrate(with_heap: bool, max_runs=60):
    experiments = [("column", tiny(), [("runout_m", _measured(column, "runout_m"), SIGMA["runout_m"])], {})]
    models = [column]
    if with_heap:
        experiments.append(("heap", heap_scene(), [("angle_of_repose_deg", _measured(heap, "angle_of_repose_deg"),
                                                    SIGMA["angle_of_repose_deg"])], {}))
        models.append(heap)
    spec = joint_spec(experiments, TWO, max_runs=max_runs)
    return spec, run_calibration(spec, joint_evaluator(models, SCATTER, wall_time_s=[2.0, 1.0])).result


def test_a_ridge_of_one_experiment_is_removed_by_a_second_of_another_kind():
    _, ridge = _calibrate(with_heap=False, max_runs=30)
    (c,) = ridge["correlation"]
    assert c["ridge"] and c["coefficient"] < -0.9
    assert any(w.startswith("ridge:") for w in ridge["warnings"])

    spec, both = _calibrate(with_heap=True)
    CalibrationResult.model_validate(both)
    (c,) = both["correlation"]
    assert not c["ridge"] and abs(c["coefficient"]) < 0.9
    assert not any(w.startswith("ridge:") or w.startswith("material card") for w in both["warnings"])
    # against the exact joint posterior (the likelihood's variance: sigma^2 + seed scatter^2)
    exact = exact_marginals([lambda x, y: 0.10 + 0.05 * (x + y), lambda x, y: 30.0 + 10.0 * (x - y)],
                            [_measured(column, "runout_m"), _measured(heap, "angle_of_repose_deg")],
                            [SIGMA[k] ** 2 + SCATTER[k] ** 2 for k in ("runout_m", "angle_of_repose_deg")])
    for p, (lo, median, hi) in zip(both["parameters"], exact):
        a, b = p["interval_95"]
        assert a <= TRUTH[p["path"]] <= b and a <= median <= b
        assert 0.8 <= (b - a) / (hi - lo) <= 2.0
        assert abs(p["estimate"] - median) <= 0.25 * (hi - lo)
        (alone,) = [q for q in ridge["parameters"] if q["path"] == p["path"]]
        assert b - a < 0.7 * (alone["interval_95"][1] - alone["interval_95"][0])

    # every experiment ran its round 0 and its confirmation; runs name their experiment
    assert [e["name"] for e in both["experiments"]] == ["column", "heap"]
    assert [e["kind"] for e in both["experiments"]] == ["column_collapse", "cylinder_lift"]
    for e, report in enumerate(both["experiments"]):
        runs = [r for r in both["runs"] if r["experiment"] == e]
        assert report["runs"] == len(runs) and {r["role"] for r in runs} == {"design", "confirmation"}
        assert len([r for r in runs if r["round"] == 0]) == 7 * 2
        (m,) = report["measurements"]
        lo, hi = m["predicted_interval_95"]
        assert lo < m["predicted"] < hi and lo < m["value"] < hi
    assert len(both["runs"]) == both["cost"]["runs"] <= 60
    assert {o["experiment"] for o in both["confirmation"]["observables"]} == {"column", "heap"}
    assert {m["experiment"] for m in both["measurements"]} == {"column", "heap"}

    # identifiability: the column sees the sum (both parameters alike), the heap their difference;
    # alone, neither pins a parameter down as well as both do
    column_report, heap_report = both["experiments"]
    for path in (MU_R, MU_T):
        assert column_report["sensitivity"][path] > 1.0 and heap_report["sensitivity"][path] > 1.0
    ridge_alone = ridge["experiments"][0]["shrink_alone"]
    assert max(ridge_alone.values()) < 0.5  # along the ridge the prior is all there is
    assert both["next_measurement"]["experiment"] in ("column", "heap")
    assert {o["experiment"] for o in both["next_measurement"]["options"]} == {"column", "heap"}

    # the material card: the estimates in the card's content, provenance naming the experiments
    card = both["material_card"]
    estimates = {p["path"]: p["estimate"] for p in both["parameters"]}
    assert card["content"]["contact"]["rolling"]["friction"] == pytest.approx(estimates[MU_R])
    assert card["content"]["contact"]["tangential"]["friction"] == pytest.approx(estimates[MU_T])
    assert card["provenance"]["source"] == "calibration"
    assert set(card["provenance"]["intervals"]) == {"contact.rolling.friction", "contact.tangential.friction"}
    assert [e["name"] for e in card["calibration"]["experiments"]] == ["column", "heap"]
    assert card["calibration"]["experiments"][1]["measurements"][0]["observable"] == "angle_of_repose_deg"
    assert card["posterior_samples"]["count"] == len(both["posterior_samples"])
    from api_schemas.materials import MaterialCardRequest

    MaterialCardRequest.model_validate({"name": card["name"], **card["content"], "provenance": card["provenance"]})


def test_the_design_runs_the_cheaper_of_two_equally_informative_experiments_more():
    one = [{"path": MU_R, "min": 0.0, "max": 1.0}]

    def angle(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * np.tanh(3.0 * v[MU_R])}

    measured = angle({MU_R: 0.35})["angle_of_repose_deg"]
    experiments = [(name, heap_scene(), [("angle_of_repose_deg", measured, 0.3)], {}) for name in ("dear", "cheap")]
    spec = joint_spec(experiments, one, max_runs=60, budget={"min_relative_shrink": 0.001, "points_per_round": 2})
    result = run_calibration(spec, joint_evaluator([angle, angle], {"angle_of_repose_deg": 0.3},
                                                   wall_time_s=[10.0, 1.0])).result
    later = [r for r in result["runs"] if r["role"] == "design" and r["round"] >= 1]
    assert later, result["stop_reason"]
    cheap = sum(1 for r in later if r["experiment"] == 1)
    assert cheap > 2 * (len(later) - cheap)
    (p,) = result["parameters"]
    assert p["interval_95"][0] <= 0.35 <= p["interval_95"][1]
    assert [e["mean_wall_time_s"] for e in result["experiments"]] == [10.0, 1.0]
    # a repeat of the cheap test shrinks the interval as much, for a tenth of the CPU-seconds
    assert result["next_measurement"]["experiment"] == "cheap"


def test_the_cpu_budget_is_shared_and_kept():
    one = [{"path": MU_R, "min": 0.0, "max": 1.0}]

    def angle(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * v[MU_R]}

    experiments = [(name, heap_scene(), [("angle_of_repose_deg", 29.2, 0.3)], {}) for name in ("a", "b")]
    # round 0: 2 x 4 points x 2 seeds x 3 s = 48 s; confirmation 2 x 4 x 3 s = 24 s; 100 s leaves 28 s: 4 points
    spec = joint_spec(experiments, one, max_runs=100, budget={"max_cpu_s": 100.0, "min_relative_shrink": 0.001})
    result = run_calibration(spec, joint_evaluator([angle, angle], {"angle_of_repose_deg": 0.3},
                                                   wall_time_s=[3.0, 3.0])).result
    # the budget is counted in the CPU-seconds the runs report (3 s each, injected): round 0 and the
    # confirmation (24 runs) fit, and no run beyond 100 s
    runs = result["cost"]["runs"]
    assert result["cost"]["max_cpu_s"] == 100.0 and result["cost"]["wall_time_s"] == pytest.approx(3.0 * runs)
    assert 24 < runs <= 100 // 3
    assert result["stop_reason"] == "budget" and result["cost"]["runs"] < 100


def test_four_parameters_across_two_experiments():
    mu_o = "scene.contact.torsion.friction"
    k_t = "scene.contact.tangential.damping_n_s_m"
    four = [{"path": p, "min": 0.0, "max": 1.0} for p in (MU_R, MU_T, mu_o)] + [
        {"path": k_t, "min": 0.01, "max": 0.1}]

    def col(v):
        return {"runout_m": 0.1 + 0.05 * v[MU_R] + 0.02 * v[mu_o], "front_m": 0.1 + 0.05 * v[MU_T]}

    def hp(v):
        return {"angle_of_repose_deg": 30.0 + 5.0 * v[mu_o] + 40.0 * v[k_t], "bulk_density_kg_m3": 1200.0 + 100.0 * v[MU_T]}

    truth = {MU_R: 0.4, MU_T: 0.6, mu_o: 0.5, k_t: 0.05}
    c, h = col(truth), hp(truth)
    experiments = [("column", tiny(), [("runout_m", c["runout_m"], 0.001), ("front_m", c["front_m"], 0.001)], {}),
                   ("heap", heap_scene(), [("angle_of_repose_deg", h["angle_of_repose_deg"], 0.1),
                                           ("bulk_density_kg_m3", h["bulk_density_kg_m3"], 2.0)], {"seeds_per_point": 3})]
    spec = joint_spec(experiments, four, max_runs=80, budget={"points_per_round": 4})
    result = run_calibration(spec, joint_evaluator([col, hp], {"runout_m": 0.001, "front_m": 0.001,
                                                               "angle_of_repose_deg": 0.1, "bulk_density_kg_m3": 2.0},
                                                   wall_time_s=[1.0, 1.0])).result
    assert len([r for r in result["runs"] if r["round"] == 0 and r["experiment"] == 1]) == 13 * 3
    assert len(result["posterior_samples"][0]) == 4 and len(result["correlation"]) == 6
    hits = sum(p["interval_95"][0] <= truth[p["path"]] <= p["interval_95"][1] for p in result["parameters"])
    assert hits >= 3


def test_an_observable_null_in_every_run_leaves_the_others_seed_scatter():
    one = [{"path": MU_R, "min": 0.0, "max": 1.0}]

    def hp(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * v[MU_R], "bulk_density_kg_m3": 1200.0}

    experiments = [("heap", heap_scene(), [("angle_of_repose_deg", 29.2, 0.3), ("bulk_density_kg_m3", 1200.0, 10.0)],
                    {})]
    spec = joint_spec(experiments, one, max_runs=14)
    evaluate = joint_evaluator([hp], {"angle_of_repose_deg": 0.3, "bulk_density_kg_m3": 1.0})

    def without_density(items):  # the fill too small for its margins: null in every run
        return [{**r, "observables": {**r["observables"], "bulk_density_kg_m3": None}} for r in evaluate(items)]

    result = run_calibration(spec, without_density).result
    angle, density = result["experiments"][0]["measurements"]
    assert angle["seed_scatter"] == pytest.approx(0.3, rel=0.6) and density["seed_scatter"] == 0.0
    assert not any("seed scatter taken as zero" in w for w in result["warnings"])
    assert any("bulk_density_kg_m3: fewer than two design points" in w for w in result["warnings"])
    (p,) = result["parameters"]
    assert p["interval_95"][0] <= (29.2 - 25.0) / 12.0 <= p["interval_95"][1]


def test_a_joint_calibration_resumes_from_a_partial_round():
    from runout.calibration import inference, propose

    one = [{"path": MU_R, "min": 0.0, "max": 1.0}]

    def angle(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * v[MU_R]}

    experiments = [("a", heap_scene(), [("angle_of_repose_deg", 29.2, 0.3)], {}),
                   ("b", heap_scene(), [("angle_of_repose_deg", 29.2, 0.3)], {"seeds_per_point": 3})]
    spec = joint_spec(experiments, one, max_runs=40)
    evaluate = joint_evaluator([angle, angle], {"angle_of_repose_deg": 0.3}, wall_time_s=[2.0, 1.0])
    first = run_calibration(spec, evaluate).result
    inference._CACHE.clear()
    runs = evaluate(propose(spec, []).items)
    assert [r["experiment"] for r in runs] == [0] * 8 + [1] * 12 and {r["of"] for r in runs} == {20}
    batch = propose(spec, runs)
    runs += evaluate(batch.items[:1])
    inference._CACHE.clear()
    rest = propose(spec, runs)
    assert rest.items == batch.items[1:]
    runs += evaluate(rest.items)
    inference._CACHE.clear()
    assert run_calibration(spec, evaluate, runs=runs).result == first
    assert [r["seed"] for r in first["runs"]] == list(range(1000, 1000 + len(first["runs"])))


def test_a_surrogate_still_guessing_gets_a_point_however_dear():
    """Two tests of one angle, the dear one (100 x the CPU-seconds) a rugged function the
    first round's four points cannot pin down: its surrogate's variance where the posterior
    lies is above its noise, so the round's first pick goes to it (runout.calibration.joint,
    "Exploration"); without that rule the per-CPU-second score gives every point to the
    cheap test, which the smooth model's surrogate already describes."""
    import runout.calibration.joint as joint
    from runout.calibration.design import Batch, propose
    from runout.calibration.inference import fit_stage

    one = [{"path": MU_R, "min": 0.0, "max": 1.0}]

    def smooth(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * np.tanh(3.0 * v[MU_R])}

    def rugged(v):
        return {"angle_of_repose_deg": 25.0 + 12.0 * np.tanh(3.0 * v[MU_R]) + 4.0 * np.sin(25.0 * v[MU_R])}

    experiments = [("cheap", heap_scene(), [("angle_of_repose_deg", smooth({MU_R: 0.35})["angle_of_repose_deg"], 0.3)], {}),
                   ("dear", heap_scene(), [("angle_of_repose_deg", rugged({MU_R: 0.35})["angle_of_repose_deg"], 0.3)], {})]
    spec = joint_spec(experiments, one, max_runs=80, budget={"min_relative_shrink": 0.001, "points_per_round": 2})
    evaluate = joint_evaluator([smooth, rugged], {"angle_of_repose_deg": 0.3}, wall_time_s=[1.0, 100.0])
    first = propose(spec, [])
    assert isinstance(first, Batch)
    runs = evaluate(first.items)
    stage = fit_stage(spec, runs)
    setup = joint._Setup(stage)
    assert joint.surrogate_noise_ratio(setup, 1) > joint.EXPLORE_RATIO > joint.surrogate_noise_ratio(setup, 0)
    seeds, costs = [2, 2], [1.0, 100.0]
    picks = joint.pick_points(stage, seeds, costs, 2, 60, 1e9)
    assert [e for e, _ in picks][0] == 1 and len(picks) == 2
    explored, joint.EXPLORE_RATIO = joint.EXPLORE_RATIO, float("inf")
    try:
        assert [e for e, _ in joint.pick_points(stage, seeds, costs, 2, 60, 1e9)] == [0, 0]
    finally:
        joint.EXPLORE_RATIO = explored
