"""An equipment request end to end without the service (issue 27): result.json validates as
a KindResult with its `equipment` block, result.h5 holds the walls, the region fields and
the deposit grid; the shipped meshes are what their code makes; a stored geometry is read
only as it was submitted."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from api_schemas.geometry import BUILTIN_GEOMETRIES
from api_schemas.request import SimulationRequest
from api_schemas.result_kinds import KindResult
from engine.stl import read_stl
from runout import geometries, geometry_sources
from runout.pipeline import run_request

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_support import tiny_equipment_request  # noqa: E402


def test_the_shipped_meshes_are_what_their_code_makes_and_the_catalogue_says():
    assert set(geometries.BUILDERS) == set(BUILTIN_GEOMETRIES)
    for name, entry in BUILTIN_GEOMETRIES.items():
        data = geometries.path_of(name).read_bytes()
        assert data == geometries.stl_bytes(name), f"{name}: run python -m runout.geometries"
        mesh = read_stl(data, "m")
        low, high = mesh.bounding_box_m
        assert mesh.triangle_count == entry["triangles"]
        assert np.allclose(low, entry["min"], atol=1e-6) and np.allclose(high, entry["max"], atol=1e-6)


def test_an_equipment_request_writes_its_block_fields_and_walls(tmp_path):
    request = SimulationRequest.model_validate(tiny_equipment_request(end_time_s=0.4))
    summary = run_request(request, tmp_path)
    result = KindResult.model_validate(json.loads((tmp_path / "result.json").read_text()))
    block = result.equipment
    assert result.scene_kind == "equipment" and result.heap is None and block is not None
    assert [w.name for w in block.walls] == ["bin", "bottom", "plug", "tray"]
    assert result.numerics.walls == ["bin", "bottom", "plug", "tray"] and result.numerics.energy_check  # no wall moves
    outlet = block.planes[0]
    assert outlet.name == "outlet" and outlet.net_mass_kg > 0.0 and outlet.back_mass_kg <= outlet.forward_mass_kg
    assert result.particles_discharged == summary["particles_discharged"]
    assert block.discharged_mass_kg + block.residual_mass_kg == pytest.approx(result.fill.total_mass_kg)
    with h5py.File(tmp_path / "result.h5") as f:
        assert f["fields/regions/bin/solid_fraction"].shape == (2, 2, 4)
        assert f["fields/regions/bin/velocity_m_s"].shape == (2, 2, 4, 3)
        assert f["fields/deposit/height_m"].shape == (6, 6)
        assert f["observables/wall_loads/bottom/force_n"].shape == (len(block.time_s) - 1, 3)
        assert set(f["walls"]) == {"bin", "bottom", "tray"}  # the plug was pulled
        unit = f["fields/deposit/height_m"].attrs["unit"]
        assert (unit.decode() if isinstance(unit, bytes) else unit) == "m"
    assert result.cost.particle_steps == result.numerics.steps * result.fill.particle_count


def _stored_request(ref: str, sha256: str | None) -> SimulationRequest:
    body = tiny_equipment_request(end_time_s=0.1)
    body["scene"]["walls"][3]["geometry"] = {"type": "stored", "ref": ref,
                                             "record": {"sha256": sha256} if sha256 else None}
    return SimulationRequest.model_validate(body)


def test_a_stored_geometry_is_read_through_the_lookup_and_only_as_it_was_recorded(tmp_path):
    data = geometries.stl_bytes("silo-chute/chute")
    ref = "0b9f3c7e-3c86-4a7b-9d8e-5a1c2e4f6a70"
    request = _stored_request(ref, hashlib.sha256(data).hexdigest())
    wall = request.scene.walls[3]
    try:
        geometry_sources.use_stored_lookup(None)
        with pytest.raises(geometry_sources.GeometryUnavailable, match="read through the service"):
            geometry_sources.wall_mesh(wall, "scene.walls[3]")
        geometry_sources.use_stored_lookup(lambda geometry_id: data if geometry_id == ref else None)
        mesh = geometry_sources.wall_mesh(wall, "scene.walls[3]")
        assert mesh.name == "tray" and len(mesh.triangles) == 8
        geometry_sources.use_stored_lookup(lambda geometry_id: data + b"\0")
        with pytest.raises(geometry_sources.GeometryUnavailable, match="not the one recorded"):
            geometry_sources.wall_mesh(wall, "scene.walls[3]")
        geometry_sources.use_stored_lookup(lambda geometry_id: None)
        with pytest.raises(geometry_sources.GeometryUnavailable, match="no longer stored"):
            run_request(request, tmp_path)
        assert not (tmp_path / "result.json").exists()
    finally:
        geometry_sources.use_stored_lookup(None)


def test_a_pour_request_runs_and_reports_its_pour(tmp_path):
    body = tiny_equipment_request(end_time_s=0.6, count=60)
    scene = body["scene"]
    del scene["fill"]
    scene["pour"] = {"centre_m": [0.0, 0.0, 0.12], "radius_m": 0.025, "mass_rate_kg_s": 0.05, "speed_m_s": 0.2}
    scene["walls"][2]["remove_at_s"] = 0.3  # the plug holds the first grains, then lets them through
    result = KindResult.model_validate(run_request(SimulationRequest.model_validate(body), tmp_path))
    pour = result.equipment.pour
    assert result.fill.height_m is None and result.fill.settling.settled
    assert pour["poured_count"] + pour["waiting_count"] == 60 and pour["poured_mass_kg"] > 0.0
    assert result.numerics.settling_steps == 0


def test_the_silo_chute_preset_discharges_onto_its_chute_and_loses_nothing(tmp_path):
    from api_schemas.presets import get_preset

    body = get_preset("silo-chute").as_json()
    body["scene"]["particles"]["count"] = 300  # the preset's 3000 take minutes: the same equipment, smaller
    body["run"]["end_time_s"] = 1.2
    result = KindResult.model_validate(run_request(SimulationRequest.model_validate(body), tmp_path))
    block = result.equipment
    assert result.particles_lost == 0 and result.particles_discharged > 0
    outlet, exit_ = block.planes
    assert outlet.net_mass_kg > 0.0 and exit_.net_mass_kg > 0.0  # through the outlet, then off the chute's end
    assert {w.name: w.removed_at_s for w in block.walls}["plug"] == 0.0
    chute = next(w for w in block.walls if w.name == "chute")
    assert chute.mean_force_n > 0.0 and chute.triangles == 8
