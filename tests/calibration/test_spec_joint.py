"""A spec of experiments (issue 28): its validation names the JSON path of every refusal."""

from __future__ import annotations

import copy
import sys
from pathlib import Path


from api_schemas.calibration import CalibrationRequest, kind_observables, minimum_spec_runs
from api_schemas.request import SimulationRequest
from tests.runout.scenes import tiny

from .models import refusal_of, MU_R, MU_T, heap_scene

GOOD = {"experiments": [
    {"name": "column", "scene": tiny(), "measurements": [{"observable": "runout_m", "value": 0.08, "sigma": 0.004}]},
    {"name": "heap", "scene": heap_scene(), "measurements": [
        {"observable": "angle_of_repose_deg", "value": 28.0, "sigma": 0.5},
        {"observable": "bulk_density_kg_m3", "value": 1200.0, "sigma": 20.0}], "seeds_per_point": 3}],
    "parameters": [{"path": MU_R, "min": 0.01, "max": 0.5}, {"path": MU_T, "min": 0.1, "max": 0.8}],
    "budget": {"max_runs": 60, "max_cpu_s": 3600.0}}


refused = refusal_of(GOOD)


def test_a_spec_of_experiments_is_valid():
    spec = CalibrationRequest.model_validate(GOOD)
    assert not spec.single_scene and [e.seeds_per_point for e in spec.experiment_list()] == [2, 3]
    assert [e.kind for e in spec.experiment_list()] == ["column_collapse", "cylinder_lift"]
    assert minimum_spec_runs(spec) == 7 * 2 + 7 * 3 + 2 * 4
    assert "scene" not in spec.model_dump(mode="json")  # the single-scene keys stay out of its dump


def test_the_single_scene_spec_is_one_experiment_named_scene():
    spec = CalibrationRequest.model_validate({"scene": tiny(), "parameters": [{"path": MU_R, "min": 0.01, "max": 0.5}],
                                              "measurements": [{"observable": "runout_m", "value": 0.08, "sigma": 0.004}],
                                              "budget": {"max_runs": 20}})
    (e,) = spec.experiment_list()
    assert spec.single_scene and e.name == "scene" and e.where == ()
    assert "experiments" not in spec.model_dump(mode="json")


def test_an_observable_the_kind_does_not_report_names_it_and_lists_those_offered():
    (loc, msg), = refused(lambda b: b["experiments"][1]["measurements"][0].update(observable="runout_m"))
    assert loc == ("experiments", 1, "measurements", 0, "observable")
    assert "experiments[1].measurements[0].observable" in msg and "cylinder_lift" in msg
    assert "angle_of_repose_deg" in msg and "bulk_density_kg_m3" in msg


def test_a_column_observable_on_a_column_experiment_only():
    (loc, msg), = refused(lambda b: b["experiments"][0]["measurements"][0].update(observable="angle_of_repose_deg"))
    assert loc == ("experiments", 0, "measurements", 0, "observable") and "runout_m" in msg


def test_a_path_unknown_in_one_experiment():
    # the column's channel is no field of a lifted cylinder
    errors = refused(lambda b: b["parameters"].append({"path": "scene.channel.width_m", "min": 0.03, "max": 0.05}))
    (loc, msg), = errors
    assert loc == ("parameters", 2, "path") and "experiments[1]" in msg and "'heap'" in msg and "channel" in msg


def test_a_range_one_experiment_refuses():
    def change(b):
        b["experiments"][1]["scene"]["scene"]["contact"]["rolling"] = None  # rolling off in the heap
    (loc, msg), = refused(change)
    assert loc == ("parameters", 0, "path") and "experiments[1]" in msg


def test_budgets_over_the_limits():
    assert refused(lambda b: b["budget"].update(max_runs=401))[0][0] == ("budget", "max_runs")
    assert refused(lambda b: b["budget"].update(max_cpu_s=0.0))[0][0] == ("budget", "max_cpu_s")
    assert refused(lambda b: b["budget"].update(max_cpu_s=1e9))[0][0] == ("budget", "max_cpu_s")
    (loc, msg), = refused(lambda b: b["budget"].update(max_runs=42))  # below 14 + 21 + 8 = 43
    assert loc == ("budget", "max_runs") and "at 2 experiments" in msg and "43" in msg


def test_one_to_four_parameters():
    five = [{"path": p, "min": 0.01, "max": 0.5} for p in (MU_R, MU_T, "scene.contact.torsion.friction")] + [
        {"path": "scene.contact.normal.damping_n_s_m", "min": 0.1, "max": 1.0},
        {"path": "scene.contact.tangential.damping_n_s_m", "min": 0.01, "max": 0.2}]
    CalibrationRequest.model_validate({**copy.deepcopy(GOOD), "parameters": five[:4],
                                       "budget": {"max_runs": 100}})
    assert refused(lambda b: b.update(parameters=five))[0][0] == ("parameters",)


def test_one_form_or_the_other():
    errors = refused(lambda b: b.update(scene=tiny()))
    assert errors[0][0] == ("scene",) and "not both" in errors[0][1]
    errors = refused(lambda b: b.pop("experiments"))
    assert errors[0][0] == ("experiments",)
    assert refused(lambda b: b.update(experiments=[]))[0][0] == ("experiments",)


def test_experiment_names_are_unique_and_scenes_pick_no_seeds():
    errors = refused(lambda b: b["experiments"][1].update(name="column"))
    assert errors[0][0] == ("experiments", 1, "name")

    def seeds(b):
        b["experiments"][1]["scene"]["run"]["seeds"] = [3, 4]
    assert refused(seeds)[0][0] == ("experiments", 1, "scene", "run", "seeds")

    def labels(b):
        b["experiments"][0]["scene"]["labels"] = {"a": "b"}
    assert refused(labels)[0][0] == ("experiments", 0, "scene", "labels")
    assert refused(lambda b: b["experiments"][0]["measurements"].append(
        dict(b["experiments"][0]["measurements"][0])))[0][0] == ("experiments", 0, "measurements", 1, "observable")


def test_every_kind_offers_its_block_by_flat_name():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
    from service_support import tiny_equipment_request, tiny_kind_request

    offered = {kind: kind_observables(SimulationRequest.model_validate(tiny_kind_request(kind)))
               for kind in ("cylinder_lift", "hopper_discharge", "rotating_drum")}
    assert {"angle_of_repose_deg", "runout_radius_m", "edge_radius_m", "bulk_density_kg_m3"} <= set(offered["cylinder_lift"])
    assert {"mass_flow_kg_s", "time_to_empty_s", "bulk_density_kg_m3"} <= set(offered["hopper_discharge"])
    assert {"dynamic_angle_deg", "torque_n_m"} <= set(offered["rotating_drum"])
    assert "bulk_density_kg_m3" not in offered["rotating_drum"]  # a drum's fill does not measure it
    assert not any("sigma" in name for names in offered.values() for name in names)
    equipment = kind_observables(SimulationRequest.model_validate(tiny_equipment_request()))
    assert {"planes.outlet.mass_flow_kg_s", "walls.bin.mean_force_n", "deposit.max_height_m",
            "regions.bin.mean_solid_fraction", "discharged_mass_kg"} <= set(equipment)


def test_runout_calibrate_stores_no_card_and_says_where_the_card_is(tmp_path):
    """store_card is the service's: a local calibration says so in its warnings and writes the card."""
    import json

    from runout.calibration.local import calibrate_locally

    from .models import evaluator, spec

    s = spec([{"path": MU_R, "min": 0.01, "max": 1.0}], [{"observable": "runout_m", "value": 0.1, "sigma": 0.003}],
             max_runs=20, store_card={"name": "sand"})
    result = calibrate_locally(s, tmp_path, 1, log=None, evaluate=evaluator(
        lambda v: {"runout_m": 0.05 + 0.1 / (1.0 + 3.0 * v[MU_R])}, {"runout_m": 0.003}))
    assert any(w.startswith("store_card: runout calibrate stores no card") for w in result["warnings"])
    written = json.loads((tmp_path / "calibration.json").read_text())
    assert written["material_card"]["id"] is None and written["warnings"] == result["warnings"]
