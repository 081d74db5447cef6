"""assemble_study on synthetic summaries: value(dt) = value* + C dt^p exactly, so the
observed order, the errors and the Richardson estimate are known in closed form."""

from __future__ import annotations

import math

import pytest

from api_schemas import StudyResult
from runout.study import assemble_study, observed_order, richardson_estimate

from .conftest import T_C_S, fake_summary

DEFAULT = [0.1, 0.05, 0.02, 0.01]
L_STAR, C_L = 0.40, 2.0e4      # run-out m, m/s^2: L = L* + C dt^2
VY_STAR, C_VY = 0.9, -300.0    # peak v_y m/s, 1/s: first order, decreasing towards v*


def runout(fraction: float) -> float:
    return L_STAR + C_L * (fraction * T_C_S) ** 2


def vy(fraction: float) -> float:
    return VY_STAR + C_VY * fraction * T_C_S


def runs_for(levels, seeds=(1,), offsets=None, **kwargs):
    offsets = offsets or {s: 0.0 for s in seeds}
    return [(f, s, fake_summary(f, runout(f) + offsets[s], vy(f) + offsets[s], -0.2, **kwargs))
            for f in levels for s in seeds]


def test_second_order_recovered_on_the_default_non_geometric_ladder(make_study):
    result = assemble_study(make_study(DEFAULT), runs_for(DEFAULT))
    est = result["richardson"]["runout_m"]
    assert est["observed_order"] == pytest.approx(2.0, abs=1e-9)
    dt1 = 0.01 * T_C_S
    assert est["remaining_error"] == pytest.approx(C_L * dt1 ** 2, rel=1e-8)
    assert est["extrapolated_value"] == pytest.approx(L_STAR, abs=1e-12)
    errors = [row["runout_error_m"] for row in result["levels"]]
    assert errors[:-1] == pytest.approx([C_L * ((f * T_C_S) ** 2 - dt1 ** 2) for f in DEFAULT[:-1]],
                                        rel=1e-9)
    assert errors[-1] is None
    vy_est = result["richardson"]["peak_vy_m_s"]
    assert vy_est["observed_order"] == pytest.approx(1.0, abs=1e-9)
    assert vy_est["extrapolated_value"] == pytest.approx(VY_STAR, abs=1e-12)
    assert [row["dt_s"] for row in result["levels"]] == pytest.approx([f * T_C_S for f in DEFAULT])
    StudyResult.model_validate(result)


def test_geometric_ladder_uses_the_closed_form():
    h = [1.0, 2.0, 4.0]
    assert observed_order(h, [5.0 + 3.0 * x ** 3 for x in h]) == pytest.approx(3.0, abs=1e-12)
    est = richardson_estimate(h, [5.0 + 3.0 * x ** 3 for x in h])
    # |v2 - v1| / (2^3 - 1) = 3 * (8 - 1) / 7 = 3
    assert est["remaining_error"] == pytest.approx(3.0) and est["extrapolated_value"] == pytest.approx(5.0)
    assert "one seed" in est["note"]


def test_seed_spread_is_the_sample_std_and_means_cancel_offsets(make_study):
    d = 1.0e-6  # seeds offset by -d, 0, +d: sample std (ddof 1) = sqrt(2 d^2 / 2) = d
    seeds = (1, 2, 3)
    result = assemble_study(make_study(DEFAULT, seeds),
                            runs_for(DEFAULT, seeds, {1: -d, 2: 0.0, 3: d}))
    for row, f in zip(result["levels"], DEFAULT):
        assert row["runout_seed_spread_m"] == pytest.approx(d, rel=1e-6)
        assert row["peak_vy_seed_spread_m_s"] == pytest.approx(d, rel=1e-6)
        assert row["peak_vz_seed_spread_m_s"] == pytest.approx(0.0, abs=1e-15)
        assert row["runout_m"] == pytest.approx(runout(f), abs=1e-15)
        assert row["runout_by_seed_m"] == pytest.approx([runout(f) - d, runout(f), runout(f) + d])
        assert row["seeds"] == [1, 2, 3]
    assert result["richardson"]["runout_m"]["observed_order"] == pytest.approx(2.0, abs=1e-6)
    assert result["richardson"]["runout_m"]["note"] is None


def test_time_step_dominates_when_its_error_exceeds_the_spread(make_study):
    d = 1.0e-7  # remaining error C dt1^2 = 2e-6 m > spread
    result = assemble_study(make_study(DEFAULT, (1, 2, 3)),
                            runs_for(DEFAULT, (1, 2, 3), {1: -d, 2: 0.0, 3: d}))
    assert result["dominant_error"] == "time_step"
    assert result["warnings"][0].startswith("dominant error: time_step")


def test_seed_dominates_and_order_is_not_claimed_below_the_noise(make_study):
    d = 0.01  # 1 cm packing scatter swamps dt-differences of micrometres
    result = assemble_study(make_study(DEFAULT, (1, 2, 3)),
                            runs_for(DEFAULT, (1, 2, 3), {1: -d, 2: 0.0, 3: d}))
    est = result["richardson"]["runout_m"]
    assert est["observed_order"] is None and est["remaining_error"] is None
    assert "not resolved" in est["note"]
    assert result["dominant_error"] == "seed"
    assert "not resolved" in result["warnings"][0]


@pytest.mark.parametrize("shift_in_spreads, verdict", [(1.01, "seed"), (2.0, "time_step")])
def test_a_level_difference_within_the_seed_noise_is_not_a_time_step_error(
        make_study, shift_in_spreads, verdict):
    # Two levels, 3 seeds offset by -s, 0, +s: spread s, standard error of the difference of
    # the means sqrt(2 s^2 / 3) = 0.816 s, so 2 standard errors = 1.63 s. A shift of 1.01 s
    # exceeds the spread but is not resolved; a shift of 2 s is.
    s, levels = 0.01, [0.02, 0.01]
    base = {0.02: 0.40 + shift_in_spreads * s, 0.01: 0.40}
    runs = [(f, seed, fake_summary(f, base[f] + off)) for f in levels
            for seed, off in zip((1, 2, 3), (-s, 0.0, s))]
    result = assemble_study(make_study(levels, (1, 2, 3)), runs)
    assert result["levels"][0]["runout_error_m"] == pytest.approx(shift_in_spreads * s)
    assert result["levels"][1]["runout_seed_spread_m"] == pytest.approx(s)
    assert result["dominant_error"] == verdict
    assert ("not resolved" in result["warnings"][0]) == (verdict == "seed")


def test_one_seed_has_no_spread_and_no_dominant_error(make_study):
    result = assemble_study(make_study(DEFAULT), runs_for(DEFAULT))
    assert all(row["runout_seed_spread_m"] is None for row in result["levels"])
    assert result["dominant_error"] is None
    assert "one seed" in result["warnings"][0]


def test_non_monotone_and_diverging_ladders_give_no_estimate():
    h = [1.0, 2.0, 4.0]
    assert observed_order(h, [1.0, 2.0, 1.5]) is None
    est = richardson_estimate(h, [1.0, 2.0, 1.5])
    assert est["observed_order"] is None and "not monotone" in est["note"]
    # differences shrink as h grows: (v3 - v2)/(v2 - v1) = 1/2 -> p = -1
    est = richardson_estimate(h, [0.0, 2.0, 3.0])
    assert est["observed_order"] == pytest.approx(-1.0) and est["remaining_error"] is None
    assert "does not converge" in est["note"]
    assert observed_order(h, [1.0, 1.0, 2.0]) is None


def test_two_levels_have_errors_but_no_order(make_study):
    levels = [0.05, 0.01]
    result = assemble_study(make_study(levels), runs_for(levels))
    assert result["levels"][0]["runout_error_m"] == pytest.approx(runout(0.05) - runout(0.01))
    assert result["richardson"]["runout_m"]["observed_order"] is None
    assert "three levels" in result["richardson"]["runout_m"]["note"]
    # dominant-error text falls back to the two finest levels' difference
    assert "difference between the two finest levels" in result["warnings"][0]


def test_costs_are_per_run_means_without_kernel_loading(make_study):
    levels = [0.05, 0.01]
    runs = [(0.05, 1, fake_summary(0.05, 0.4, wall_s=3.0, compile_s=2.0, steps=100)),
            (0.05, 2, fake_summary(0.05, 0.4, wall_s=1.5, steps=103)),
            (0.01, 1, fake_summary(0.01, 0.4, wall_s=5.0, steps=500, warnings=["soft contact"])),
            (0.01, 2, fake_summary(0.01, 0.4, wall_s=7.0, steps=500))]
    result = assemble_study(make_study(levels, (1, 2)), runs)
    coarse, fine = result["levels"]
    assert coarse["wall_time_s"] == pytest.approx(1.25)  # (3 - 2 + 1.5) / 2
    assert coarse["steps"] == 102 and coarse["particle_steps"] == 1015  # round(101.5), round(1015)
    assert fine["wall_time_s"] == pytest.approx(6.0)
    assert "level t_c*0.01, seed 1: soft contact" in result["warnings"]


def test_missing_peaks_give_null_peak_columns(make_study):
    levels = [0.05, 0.02, 0.01]
    runs = [(f, 1, fake_summary(f, runout(f), vy_m_s=None)) for f in levels]
    runs[0][2]["peaks"] = {"vy": {"value_m_s": math.nan}, "vz": {"value_m_s": math.nan}}
    result = assemble_study(make_study(levels), runs)
    assert all(row["peak_vy_m_s"] is None and row["peak_vz_error_m_s"] is None
               for row in result["levels"])
    assert result["richardson"]["peak_vy_m_s"] is None


def test_incomplete_or_foreign_runs_are_refused(make_study):
    study = make_study([0.05, 0.01], (1, 2))
    runs = runs_for([0.05, 0.01], (1, 2))
    with pytest.raises(ValueError, match="lacks seeds"):
        assemble_study(study, runs[:-1])
    with pytest.raises(ValueError, match="not a level"):
        assemble_study(study, runs + [(0.02, 1, runs[0][2])])
    with pytest.raises(ValueError, match="two runs"):
        assemble_study(study, runs + [runs[0]])


def test_a_run_at_a_studied_level_gets_the_study_estimates():
    from runout.study import study_error_estimates

    study = {"levels": [
        {"dt_fraction_of_tc": 0.05, "dt_s": 5e-5, "seeds": [1, 2], "runout_error_m": 0.004,
         "runout_seed_spread_m": 0.01, "peak_vy_error_m_s": 0.02, "peak_vy_seed_spread_m_s": 0.05},
        {"dt_fraction_of_tc": 0.02, "dt_s": 2e-5, "seeds": [1, 2], "runout_error_m": None,
         "runout_seed_spread_m": 0.012}],
        "richardson": {"runout_m": {"observed_order": None, "remaining_error": None}}}
    coarse = study_error_estimates(study, 5e-5, "study X")
    assert coarse["study"]["runout_m"] == 0.004 and coarse["study"]["peak_vy_m_s"] == 0.02
    assert coarse["seed_spread"] == {"method": "study X: sample standard deviation over its 2 seeds at this dt",
                                     "runout_m": 0.01, "seeds": 2, "peak_vy_m_s": 0.05}
    finest = study_error_estimates(study, 2e-5, "study X")
    assert "study" not in finest  # no Richardson estimate: nothing is invented
    assert finest["seed_spread"]["runout_m"] == 0.012
    assert study_error_estimates(study, 3e-5, "study X") == {}  # no such level


def test_scene_fingerprint_ignores_dt_and_seed_but_not_the_scene():
    from api_schemas import get_preset
    from runout.study import scene_fingerprint

    base = get_preset("paper-mono-a1.1")
    body = base.as_json()
    body["run"].update(seed=9, dt_fraction_of_tc=0.01)
    same = type(base).model_validate(body)
    body["scene"]["particles"]["count"] = 499
    other = type(base).model_validate(body)
    assert scene_fingerprint(base) == scene_fingerprint(same) != scene_fingerprint(other)
