"""RunResult: issue 3's paths exist, blocks are strict, estimates are never invented."""

from __future__ import annotations

import copy

import pytest

from api_schemas import RunResult

RESULT = {
    "column": {
        "particle_count": 500, "total_mass_kg": 4.189, "height_m": 0.166, "aspect_ratio": 1.107,
        "psd": {"d10_m": 0.02, "d50_m": 0.02, "d60_m": 0.02, "uniformity_coefficient": 1.0,
                "number_mean_radius_m": 0.01, "mass_mean_radius_m": 0.01,
                "min_radius_m": 0.01, "max_radius_m": 0.01},
        "settling": {"settled": True, "settling_time_s": 0.8, "kinetic_energy_ratio": 5e-5,
                     "criterion": {"kinetic_energy_ratio": 1e-4, "min_time_s": 0.2, "max_time_s": 10.0},
                     "fill_method": "random sequential addition"},
        "settled_max_overlap_ratio": 0.002,
    },
    "contact": {"collision_time_s": 1.438e-3, "restitution": 0.918, "limiting_contact": "particle-wall",
                "stable_dt_s": 3e-4, "limiting_mode": "particle-wall normal"},
    "numerics": {"dt_s": 2.876e-5, "dt_fraction_of_tc": 0.02, "steps": 114727, "settling_steps": 27800,
                 "collapse_steps": 86927, "max_overlap_ratio": 0.004, "neighbour_rebuilds": 300,
                 "integrator": "velocity Verlet", "kernel_variant": "rolling+torsion"},
    "runout": {"final_m": 0.39, "time_s": [0.0, 1.0, 2.0], "length_m": [0.15, 0.38, 0.39], "mass_fraction": 0.95,
               "front_final_m": 0.41, "furthest_final_m": 0.47, "definition": "95% mass quantile"},
    "profiles": {"deposit_height_at_back_wall_m": 0.1, "final_slope_angle_deg": 14.0, "bin_width_m": 0.02},
    "peaks": {"vy": {"value_m_s": 1.2, "time_s": 0.3, "y_m": 0.2, "z_m": 0.05},
              "vz": {"value_m_s": -0.9, "time_s": 0.2, "y_m": 0.1, "z_m": 0.1}},
    "cost": {"wall_time_s": 30.0, "particle_steps": 57363500, "particle_steps_per_s": 2.1e6,
             "compile_time_s": 3.0, "stepping_wall_time_s": 27.3, "runs": 2},
    "accuracy": {"dt_s": 2.876e-5, "dt_fraction_of_tc": 0.02, "note": None,
                 "estimates": {"time_step": {"method": "companion run at 2 dt", "runout_m": 0.004,
                                             "peak_vy_m_s": 0.02, "peak_vz_m_s": 0.01}}},
    "warnings": ["column did not meet the settling criterion"],
}

CONTRACT_PATHS = [
    "column.particle_count", "column.total_mass_kg", "column.height_m", "column.aspect_ratio",
    "contact.collision_time_s", "contact.restitution",
    "numerics.dt_s", "numerics.steps", "numerics.max_overlap_ratio",
    "runout.final_m", "runout.time_s", "runout.length_m", "runout.mass_fraction",
    *[f"peaks.{c}.{k}" for c in ("vy", "vz") for k in ("value_m_s", "time_s", "y_m", "z_m")],
    "cost.wall_time_s", "cost.particle_steps", "cost.particle_steps_per_s", "cost.compile_time_s",
    "accuracy.dt_fraction_of_tc", "accuracy.estimates.time_step.runout_m", "warnings",
]


def _get(tree: dict, dotted: str):
    for key in dotted.split("."):
        tree = tree[key]
    return tree


def test_contract_paths_survive_validation():
    dumped = RunResult.model_validate(RESULT).model_dump(mode="json")
    for path in CONTRACT_PATHS:
        assert _get(dumped, path) == _get(RESULT, path), path
    assert dumped["schema_version"] == 1


def test_fields_summary_block():
    data = copy.deepcopy(RESULT)
    data["fields"] = {"spacing_m": 0.01, "kernel_width_m": 0.01, "cutoff_multiple": 3.0, "ny": 215, "nz": 35,
                      "frames": 126, "stored": False}
    assert RunResult.model_validate(data).fields.stored is False


def test_optional_blocks_may_be_absent():
    data = copy.deepcopy(RESULT)
    for block in ("profiles", "peaks", "warnings"):
        del data[block]
    result = RunResult.model_validate(data)
    assert result.peaks is None and result.warnings == []


@pytest.mark.parametrize("path", ["", "column", "column.psd", "column.settling.criterion", "runout",
                                  "peaks.vy", "cost", "accuracy.estimates", "accuracy.estimates.time_step"])
def test_unknown_keys_refused(path):
    data = copy.deepcopy(RESULT)
    (_get(data, path) if path else data)["extra_key"] = 1
    with pytest.raises(ValueError, match="extra_key"):
        RunResult.model_validate(data)


@pytest.mark.parametrize("estimates", [None, {}, {"seed_spread": None}])
def test_missing_estimates_must_say_so(estimates):
    data = copy.deepcopy(RESULT)
    data["accuracy"]["estimates"] = estimates
    with pytest.raises(ValueError, match="note"):
        RunResult.model_validate(data)
    data["accuracy"]["note"] = "no error estimate available"
    assert RunResult.model_validate(data).accuracy.note == "no error estimate available"


def test_estimates_need_a_method_and_a_non_negative_error():
    data = copy.deepcopy(RESULT)
    del data["accuracy"]["estimates"]["time_step"]["method"]
    with pytest.raises(ValueError, match="method"):
        RunResult.model_validate(data)
    data = copy.deepcopy(RESULT)
    data["accuracy"]["estimates"]["time_step"]["runout_m"] = -0.1
    with pytest.raises(ValueError, match="runout_m"):
        RunResult.model_validate(data)


def test_steps_and_series_must_be_consistent():
    data = copy.deepcopy(RESULT)
    data["numerics"]["steps"] += 1
    with pytest.raises(ValueError, match="settling_steps"):
        RunResult.model_validate(data)
    data = copy.deepcopy(RESULT)
    data["runout"]["front_m"] = [0.16, 0.40]  # three output times
    with pytest.raises(ValueError, match="equal lengths"):
        RunResult.model_validate(data)


def test_over_damped_contact_and_empty_peaks_are_null():
    data = copy.deepcopy(RESULT)
    data["contact"]["collision_time_s"] = None
    data["contact"]["restitution"] = 0.0
    data["peaks"]["vz"] = {"value_m_s": None, "time_s": None, "y_m": None, "z_m": None}
    result = RunResult.model_validate(data)
    assert result.contact.collision_time_s is None and result.peaks.vz.value_m_s is None
