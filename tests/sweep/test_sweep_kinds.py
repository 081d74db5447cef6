"""Sweeps of the bench-test scene kinds (issue 27 section 1): a parameter path is any numeric
field of the kind's scene, aspect_ratio sets a cylinder lift's count and is refused where it
means nothing, the points carry the kind's block observables (seed mean, spread, the block
itself) and a lift's aspect-ratio sweep is fitted beside Lube et al. (2004); one tiny real
heap sweep end to end through runout.sweep_runner."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from pydantic import ValidationError

from api_schemas.sweep import SweepRequest, SweepResult, count_for_lift_aspect_ratio
from runout.sweep import EDGE_FIT_MODEL, HEADLINES, LIFT_FIT_MODEL, LUBE_2004, assemble_sweep, point_requests
from runout.writers.sweep_plot import write_sweep_plots

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_kind_request  # noqa: E402

FRICTION = "scene.contact.tangential.friction"


def kind_sweep(kind: str, parameters: list[dict], count: int = 120, **extra) -> SweepRequest:
    return SweepRequest.model_validate({"scene": tiny_kind_request(kind, count=count), "parameters": parameters,
                                        **extra})


def errors_of(kind: str, parameters: list[dict]) -> dict:
    with pytest.raises(ValidationError) as caught:
        kind_sweep(kind, parameters)
    return {e["loc"]: e for e in caught.value.errors()}


# --- the spec ------------------------------------------------------------------------


def test_aspect_ratio_sets_a_cylinder_lifts_count_from_the_tubes_volume():
    sweep = kind_sweep("cylinder_lift", [{"path": "aspect_ratio", "values": [0.5, 1.0, 2.0]}], packing_fraction=0.6)
    r0, r_max = 0.03, 0.003  # tiny_kind_request's tube and grains
    volume = 4.0 / 3.0 * math.pi * r_max**3
    expected = [round((a * r0 - 2 * r_max) * 0.6 * math.pi * r0**2 / volume) for a in (0.5, 1.0, 2.0)]
    counts = [request.scene.particles.count for _, _, request in point_requests(sweep)]
    assert counts == expected == [count_for_lift_aspect_ratio(sweep.scene.scene, a, 0.6) for a in (0.5, 1.0, 2.0)]
    # the count is the point's: a tiny_kind_request count given beside aspect_ratio is replaced
    assert all(r.scene.kind == "cylinder_lift" and r.outputs == [] for _, _, r in point_requests(sweep))


@pytest.mark.parametrize("kind", ["hopper_discharge", "rotating_drum"])
def test_aspect_ratio_is_refused_where_it_means_nothing(kind):
    errors = errors_of(kind, [{"path": "aspect_ratio", "values": [1.0, 2.0]}])
    error = errors[("parameters", 0, "path")]
    assert error["type"] == "not_for_kind" and kind in error["msg"] and '"aspect_ratio"' in error["msg"]


def test_a_path_names_a_field_of_the_kinds_own_scene():
    sweep = kind_sweep("hopper_discharge", [{"path": "scene.hopper.outlet_diameter_m", "values": [0.025, 0.03]},
                                            {"path": FRICTION, "values": [0.3, 0.6]}], seeds=[1, 2])
    runs = point_requests(sweep)
    assert len(runs) == 8 and {r.scene.hopper.outlet_diameter_m for _, _, r in runs} == {0.025, 0.03}
    assert all(not r.run.seeds and not r.run.companion_run and r.outputs == [] for _, _, r in runs)
    error = errors_of("hopper_discharge", [{"path": "scene.channel.width_m", "values": [0.1]}])[("parameters", 0, "path")]
    assert error["type"] == "unknown_path" and "'scene.channel.width_m'" in error["msg"] and "hopper" in error["msg"]
    error = errors_of("hopper_discharge", [{"path": "scene.hopper.outlet_diameter_m", "values": [0.001]}])
    assert "= 0.001 is outside its allowed range [0.005, 10]" in error[("parameters", 0, "values", 0)]["msg"]
    error = errors_of("hopper_discharge", [{"path": "scene.hopper.outlet_diameter_m", "values": [0.07]}])
    assert "must be below scene.hopper.diameter_m" in error[("parameters", 0, "values", 0)]["msg"]


def test_a_drums_swept_froude_number_replaces_its_speed():
    sweep = kind_sweep("rotating_drum", [{"path": "scene.drum.froude_number", "values": [0.01, 0.05]}])
    drums = [r.scene.drum for _, _, r in point_requests(sweep)]
    assert [(d.speed_rpm, d.froude_number) for d in drums] == [(None, 0.01), (None, 0.05)]
    error = errors_of("rotating_drum", [{"path": "scene.drum.froude_number", "values": [1.0]}])
    assert "is outside its allowed range (0, 1)" in error[("parameters", 0, "values", 0)]["msg"]


# --- the table, from synthetic kind results ---------------------------------------------


def heap_result(runout_m: float, a: float, angle: float | None, *, r0: float = 0.03, count: int = 300,
                edge_m: float | None = None) -> dict:
    """The keys of a cylinder_lift result.json a sweep reads (api_schemas.result_kinds); a
    result made before the heap's edge has none (edge_m None)."""
    edge = {} if edge_m is None else {"edge_radius_m": edge_m}
    return {"scene_kind": "cylinder_lift", "fill": {"particle_count": count},
            "heap": {"angle_of_repose_deg": angle, "angle_of_repose_sigma_deg": 1.0, "angle_method": "sectors",
                     "runout_radius_m": runout_m, **edge, "final_height_m": 0.5 * a * r0, "aspect_ratio": a,
                     "initial_height_m": a * r0, "cylinder_radius_m": r0, "lift_speed_m_s": None,
                     "profile": {"r_m": [0.0], "h_m": [0.01]}, "time_s": [0.0, 0.1]},
            "numerics": {"stopped_at_s": 0.4}, "particles_lost": 1, "drum": None,
            "cost": {"wall_time_s": 2.0, "compile_time_s": 0.5, "particle_steps": 1000}, "warnings": ["w"]}


def test_a_kinds_points_carry_its_block_means_spreads_and_block():
    sweep = kind_sweep("cylinder_lift", [{"path": FRICTION, "values": [0.3, 0.6]}], seeds=[1, 2])
    runs = [(i, seed, heap_result(0.04 + 0.01 * i + 0.001 * seed, 0.5, 30.0 + i + seed if (i, seed) != (1, 2) else None))
            for i, seed, _ in point_requests(sweep)]
    result = assemble_sweep(sweep, runs[::-1])
    SweepResult.model_validate(result)
    assert (result["scene_kind"], result["block"], result["headline"]) == ("cylinder_lift", "heap", "angle_of_repose_deg")
    first, second = result["points"]
    angle = first["observables"]["angle_of_repose_deg"]
    assert angle == {"mean": 31.5, "seed_spread": pytest.approx(np.std([31.0, 32.0], ddof=1)), "by_seed": [31.0, 32.0]}
    assert second["observables"]["angle_of_repose_deg"] == {"mean": None, "seed_spread": None, "by_seed": [32.0, None]}
    assert first["observables"]["runout_radius_m"]["mean"] == pytest.approx(0.0415)
    assert "lift_speed_m_s" not in first["observables"] and "angle_method" not in first["observables"]  # numbers only
    assert first["observables"]["normalised_runout"]["mean"] == pytest.approx((0.0415 - 0.03) / 0.03)
    assert first["lube_normalised_runout"] == pytest.approx(1.24 * 0.5)
    assert first["heap"]["runout_radius_m"] == pytest.approx(0.041) and first["heap"]["profile"] == {"r_m": [0.0], "h_m": [0.01]}
    assert first["particle_count"] == 300 and first["particles_lost"] == 2 and first["stopped_at_s"] == 0.4
    assert first["cost"] == {"runs": 2, "wall_time_s": 3.0, "particle_steps": 2000}
    assert result["fit"] is None and result["reference"] is None and len(result["warnings"]) == 4
    for column_key in ("runout_m", "aspect_ratio", "height_m", "runout_by_seed_m"):
        assert column_key not in first


def test_a_lifts_aspect_ratio_sweep_is_fitted_beside_lube():
    sweep = kind_sweep("cylinder_lift", [{"path": "aspect_ratio", "values": [0.5, 1.0, 2.0]}], seeds=[1, 2])
    lam, alpha, r0 = 1.1, 0.8, 0.03
    runs = []
    for i, seed, request in point_requests(sweep):
        a = 0.98 * sweep.points()[i]["aspect_ratio"]
        runout = r0 * (1.0 + lam * a**alpha) + (0.0003 if seed == 1 else -0.0003)
        runs.append((i, seed, heap_result(runout, a, 30.0, count=request.scene.particles.count)))
    result = assemble_sweep(sweep, runs)
    SweepResult.model_validate(result)
    fit = result["fit"]
    assert fit["model"] == LIFT_FIT_MODEL and fit["points"] == 3 and fit["weighted"]
    assert fit["lambda"] == pytest.approx(lam, rel=1e-3) and fit["alpha"] == pytest.approx(alpha, rel=1e-3)
    assert result["reference"] == LUBE_2004 and result["packing_fraction"] == sweep.resolved_packing_fraction()
    assert [p["particle_count"] for p in result["points"]] == [r.scene.particles.count for _, s, r in
                                                                  point_requests(sweep) if s == 1]
    assert "toe_fit" not in result and "normalised_edge" not in result["points"][0]["observables"]  # no edges


def test_a_lifts_edge_is_fitted_as_the_deposits_extent(tmp_path):
    """The heap's edge, what Lube et al. 2004 measure, gets its own normalised run-out and fit
    (toe_fit: the deposit's extent, as the channel's toe) and is drawn beside the 95 % radius."""
    sweep = kind_sweep("cylinder_lift", [{"path": "aspect_ratio", "values": [0.5, 1.0, 2.0]}], seeds=[1, 2])
    r0 = 0.03
    runs = []
    for i, seed, request in point_requests(sweep):
        a = sweep.points()[i]["aspect_ratio"]
        edge = r0 * (1.0 + 1.5 * a**0.6) + (0.0002 if seed == 1 else -0.0002)
        runs.append((i, seed, heap_result(r0 * (1.0 + 1.1 * a**0.8), a, 30.0, edge_m=edge,
                                          count=request.scene.particles.count)))
    result = assemble_sweep(sweep, runs)
    SweepResult.model_validate(result)
    edge_fit = result["toe_fit"]
    assert edge_fit["model"] == EDGE_FIT_MODEL and edge_fit["points"] == 3
    assert edge_fit["lambda"] == pytest.approx(1.5, rel=1e-3) and edge_fit["alpha"] == pytest.approx(0.6, rel=1e-3)
    assert result["fit"]["lambda"] == pytest.approx(1.1, rel=1e-3)  # the 95 % radius keeps its own fit
    point = result["points"][1]
    assert point["observables"]["normalised_edge"]["mean"] == pytest.approx(1.5)
    assert point["observables"]["edge_radius_m"]["mean"] == pytest.approx(r0 * 2.5)
    from runout.writers.sweep_plot import write_normalised_runout_chart

    assert write_normalised_runout_chart(tmp_path / "n.png", result).stat().st_size > 0


def test_the_headline_is_charted_and_a_kind_without_one_charts_its_first_number(tmp_path, monkeypatch):
    sweep = kind_sweep("cylinder_lift", [{"path": "aspect_ratio", "values": [0.5, 1.0, 2.0]}])
    runs = [(i, seed, heap_result(0.03 * (1 + a["aspect_ratio"]), a["aspect_ratio"], 30.0))
            for (i, seed, _), a in zip(point_requests(sweep), sweep.points())]
    result = assemble_sweep(sweep, runs)
    assert write_sweep_plots(tmp_path, result) == ["angle_of_repose_deg.png", "normalised_runout.png"]
    # no headline of its own (a kind added later): the block's first numeric field
    monkeypatch.delitem(HEADLINES, "cylinder_lift")
    runs = [(i, seed, heap_result(0.04, 0.5, None)) for i, seed, _ in runs]
    result = assemble_sweep(sweep, runs)
    assert result["headline"] == "angle_of_repose_sigma_deg"
    # a kind's block under its own name (equipment, say) is carried and charted the same way
    other = json.loads(json.dumps(result))
    other.update(scene_kind="equipment", block="equipment", headline="power_w")
    for point in other["points"]:
        point["equipment"] = point.pop("heap")
        point["observables"] = {"power_w": point["observables"]["angle_of_repose_sigma_deg"]}
    SweepResult.model_validate(other)
    (tmp_path / "other").mkdir()
    assert write_sweep_plots(tmp_path / "other", other) == ["power_w.png"]
    other["points"][0]["equipment"] = 3.0  # an extra key must be a block
    with pytest.raises(ValidationError):
        SweepResult.model_validate(other)


# --- one real heap sweep ---------------------------------------------------------------


def test_a_real_heap_sweep_over_friction_through_the_local_runner(tmp_path):
    from runout.sweep_runner import run_sweep_locally

    sweep = kind_sweep("cylinder_lift", [{"path": FRICTION, "values": [0.3, 0.6]}], seeds=[1])
    result = run_sweep_locally(sweep, tmp_path)
    data = json.loads((tmp_path / "sweep.json").read_text())
    SweepResult.model_validate(data)
    assert data == result and data["scene_kind"] == "cylinder_lift" and data["block"] == "heap"
    for point, friction in zip(data["points"], (0.3, 0.6)):
        assert point["values"] == {FRICTION: friction} and point["particle_count"] == 120
        heap = point["observables"]
        assert heap["runout_radius_m"]["mean"] == pytest.approx(point["heap"]["runout_radius_m"])
        assert heap["runout_radius_m"]["mean"] > 0.9 * 0.03 and heap["aspect_ratio"]["mean"] > 0
        assert heap["runout_radius_m"]["seed_spread"] is None  # one seed
        assert point["cost"]["runs"] == 1 and point["cost"]["particle_steps"] > 0
    plots = data["plots"]
    assert plots in (["angle_of_repose_deg.png"], [])  # none when no heap had a flank to fit
    for name in plots:
        assert (tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with h5py.File(tmp_path / "sweep.h5") as f:
        assert json.loads(f.attrs["sweep"])["points"] == data["points"]
        assert f["points/runout_radius_m"].attrs["units"] == "m"
        assert f["points/runout_radius_m_by_seed"].shape == (2, 1)
        assert f["points/values/0"].attrs["path"] == FRICTION


def test_an_equipment_blocks_named_entries_are_swept_observables_by_name():
    from api_schemas.result_kinds import flat_block

    block = {"planes": [{"name": "outlet", "mass_flow_kg_s": 1.5, "net_mass_series_kg": [0.0, 1.0]}],
             "walls": [{"name": "silo", "mean_force_n": 20.0, "mean_force_vector_n": [0.0, 0.0, -20.0]}],
             "runout": {"final_m": 0.4, "series_m": [0.1]}, "residual_mass_kg": 0.25, "time_s": [0.0, 1.0]}
    assert flat_block(block) == {"planes.outlet.mass_flow_kg_s": 1.5, "walls.silo.mean_force_n": 20.0,
                                 "runout.final_m": 0.4, "residual_mass_kg": 0.25}
