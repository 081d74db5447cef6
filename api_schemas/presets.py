"""The seed paper's four cases as built-in scenes (`runout presets`, `GET /v1/presets`).

All share the seed's channel (2.150 x 0.150 x 0.350 m, gate at 0.150 m), density
2000 kg/m^3, Table 1's contact law for particles and walls, g = 9.81 m/s^2, a 2.5 s
collapse at dt = t_c/50 and seed 1. The polydisperse PSD interpolates the radius linearly
between 5e-3 and 1.5e-2 m by number (the seed's Figure 2); the seed keeps the total mass
of the monodisperse columns, so it uses 405 and 809 particles instead of 500 and 1000.
Outputs are every 0.02 s so that the peak-velocity times of Table 2 are resolved.

`paper-mono-a1.1-restitution` (issue 26) is paper-mono-a1.1 with its normal law given as a
designer would, restitution and collision time; PRESET_VARIANTS maps it to the seed case it
restates, whose paper values it shares. `paper-mono-a1.1-hertz` is that column under the
Hertz-Mindlin law (HERTZ_CONTACT): another material, so no paper values.
"""

from __future__ import annotations

from typing import Any

from pydantic import TypeAdapter

from .request import SCHEMA_EXAMPLES, SimulationRequest
from .scene import Scene
from .equipment import EquipmentScene
from .scene_kinds import AnyScene, CylinderLiftScene, HopperDischargeScene, RotatingDrumScene
from .seed_reference import SEED_CASES, SeedCase


_TABLE1_NORMAL = {"stiffness_n_m": 2.0e4, "damping_n_s_m": 0.5}
#: Table 1's normal law as e and t_c: the restitution and collision time of two R = 0.01 m grains
#: of 2000 kg/m^3 with k_n = 2e4 N/m, gamma_n = 0.5 N s/m (engine.contact_law.restitution and
#: collision_time_s on m_eff = m / 2, repr-exact). Derived back on the same reference mass they
#: give gamma_n = 0.5 exactly and k_n = 19999.999999999996 N/m, one double (3.6e-12 N/m) below
#: 2e4: no pair of doubles (e, t_c) round-trips to both (docs/contact-laws.md).
TABLE1_RESTITUTION = 0.9177405264356849
TABLE1_COLLISION_TIME_S = 0.0014382727102508054


_FRICTION = {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1}
#: paper-mono-a1.1-hertz's law (issue 26): the seed's column under Hertz-Mindlin with a reduced
#: modulus, particles and walls of one material, the seed's rolling spring-dashpot-slider, no torsion
HERTZ_CONTACT = {
    "model": "hertz_mindlin",
    "hertz_mindlin": {"young_modulus_pa": 1.0e7, "poisson_ratio": 0.3, "restitution": 0.5, "sliding_friction": 0.5},
    "rolling": {**_FRICTION, "friction": 0.05},
}


def _seed_contact(normal: dict[str, float]) -> dict[str, Any]:
    return {"normal": dict(normal), "tangential": {**_FRICTION, "friction": 0.5},
            "rolling": {**_FRICTION, "friction": 0.05}, "torsion": {**_FRICTION, "friction": 0.05}}


def _seed_request(psd: dict[str, Any], count: int, normal: dict[str, float] = _TABLE1_NORMAL,
                  contact: dict[str, Any] | None = None) -> SimulationRequest:
    return SimulationRequest.model_validate({
        "scene": {
            "channel": {"length_m": 2.15, "width_m": 0.15, "height_m": 0.35, "reservoir_length_m": 0.15},
            "material": {"density_kg_m3": 2000.0},
            "particles": {"psd": psd, "count": count},
            "contact": contact or _seed_contact(normal),
            "gravity_m_s2": 9.81,
        },
        "run": {"end_time_s": 2.5, "dt_fraction_of_tc": 0.02, "output_interval_s": 0.02, "seed": 1},
        "outputs": ["runout", "profiles", "fields", "peaks"],
    })


def _bench_request(kind_block: dict[str, Any], count: int, end_time_s: float) -> SimulationRequest:
    """A bench-test scene (issue 27) of the seed's grains and linear law, stopped at rest."""
    return SimulationRequest.model_validate({
        "scene": {**kind_block, "material": {"density_kg_m3": 2000.0}, "particles": {"psd": _MONO, "count": count},
                  "contact": _seed_contact(_TABLE1_NORMAL), "gravity_m_s2": 9.81},
        "run": {"end_time_s": end_time_s, "dt_fraction_of_tc": 0.02, "output_interval_s": 0.01, "seed": 1,
                "stop_at_rest": True},
    })


#: silo-chute (issue 27): the shipped silo (R = 0.2 m, a 30-degree cone to a D = 0.12 m outlet at z = 0) and
#: chute below it (runout/geometries), plugged while 3000 of the seed's grains settle, unplugged at t = 0
SILO_CHUTE = {
    "kind": "equipment",
    "walls": [{"name": "silo", "geometry": {"type": "builtin", "name": "silo-chute/silo"}},
              {"name": "chute", "geometry": {"type": "builtin", "name": "silo-chute/chute"}},
              {"name": "plug", "geometry": {"type": "disc", "radius_m": 0.06, "z_m": 0.0}, "remove_at_s": 0.0}],
    "fill": {"floor_m": 0.2425, "centre_xy_m": [0.0, 0.0], "radius_m": 0.2},
    "measuring_planes": [{"name": "outlet", "point_m": [0.0, 0.0, -0.03], "normal": [0.0, 0.0, -1.0],
                          "radius_m": 0.1},
                         {"name": "chute_exit", "point_m": [0.0, 0.8, -0.5], "normal": [0.0, 1.0, 0.0]}],
    "regions": [{"name": "chute", "low_m": [-0.12, -0.15, -0.6], "high_m": [0.12, 0.85, 0.0], "cells": [1, 10, 1]}],
    "deposit_grid": {"x_m": [-0.2, 0.2], "y_m": [-0.2, 0.2], "cells": [8, 8]},
    "sink_z_m": -0.8,
    # grains leave the chute's end at about 3 m/s and fly some 0.6 m on before they reach the sink: the
    # default domain (10 diameters around the walls) would count them lost
    "domain": {"low_m": [-0.6, -0.6, -0.9], "high_m": [0.6, 2.0, 1.0]},
}
#: paper-mono-a1.1-mesh (issue 27): the seed's channel from the shipped STL, its gate a rectangle removed at t = 0
PAPER_CHANNEL_MESH = {
    "kind": "equipment",
    "walls": [{"name": "channel", "geometry": {"type": "builtin", "name": "paper-channel/channel"}},
              {"name": "gate", "geometry": {"type": "rectangle", "corner_m": [0.0, 0.15, 0.0],
                                            "edge_a_m": [0.15, 0.0, 0.0], "edge_b_m": [0.0, 0.0, 0.35]},
               "remove_at_s": 0.0}],
    "fill": {"floor_m": 0.0, "x_m": [0.0, 0.15], "y_m": [0.0, 0.15]},
    "runout": {"axis": "y", "origin_m": 0.0, "mass_fraction": 0.95},
    "deposit_grid": {"x_m": [0.0, 0.15], "y_m": [0.0, 2.15], "cells": [1, 86]},
}


def _mesh_seed_request() -> SimulationRequest:
    """paper-mono-a1.1 with its channel of mesh walls: the seed's grains, law and run."""
    body = _seed_request(_MONO, 500).as_json()
    scene = {k: v for k, v in body["scene"].items() if k != "channel"}
    return SimulationRequest.model_validate({**body, "scene": {**scene, **PAPER_CHANNEL_MESH}, "outputs": []})


_MONO = {"kind": "monodisperse", "radius_m": 0.01}
_POLY = {"kind": "table", "radius_m": [5.0e-3, 1.5e-2], "cumulative_fraction": [0.0, 1.0], "basis": "number"}

PRESETS: dict[str, SimulationRequest] = {
    "paper-mono-a1.1": _seed_request(_MONO, 500),
    "paper-poly-a1.1": _seed_request(_POLY, 405),
    "paper-mono-a2.2": _seed_request(_MONO, 1000),
    "paper-poly-a2.2": _seed_request(_POLY, 809),
    # issue 26: the same scene as paper-mono-a1.1, its normal law in a designer's terms
    "paper-mono-a1.1-restitution": _seed_request(
        _MONO, 500, {"restitution": TABLE1_RESTITUTION, "collision_time_s": TABLE1_COLLISION_TIME_S}),
    # issue 26: the same column under Hertz-Mindlin (E = 1e7 Pa, nu = 0.3, e = 0.5, mu_s = 0.5)
    "paper-mono-a1.1-hertz": _seed_request(_MONO, 500, contact=HERTZ_CONTACT),
    # issue 27: the bench tests, of the seed's grains and law
    "heap-lift-a1": _bench_request({"kind": "cylinder_lift", "cylinder": {"radius_m": 0.1}}, 450, 3.0),
    "hopper-flat": _bench_request({"kind": "hopper_discharge", "hopper": {
        "shape": "flat", "diameter_m": 0.4, "height_m": 0.4, "outlet_diameter_m": 0.12}}, 3000, 10.0),
    "drum-rolling": _bench_request({"kind": "rotating_drum", "drum": {
        "diameter_m": 0.3, "depth_m": 0.1, "froude_number": 0.003}}, 300, 15.0),
    "silo-chute": _bench_request(SILO_CHUTE, 3000, 8.0),
    "paper-mono-a1.1-mesh": _mesh_seed_request(),
}
"""Preset name -> validated request (frozen: share them, copy them to change them)."""

PRESET_VARIANTS: dict[str, str] = {"paper-mono-a1.1-restitution": "paper-mono-a1.1"}
"""A preset that restates a seed case in other terms -> that seed case's preset (the paper's
values, api_schemas.seed_reference, are that case's)."""
PRESET_OTHER_LAWS: tuple[str, ...] = ("paper-mono-a1.1-hertz",)
"""Presets of a seed column under another contact law: no paper values (seed_case is None)."""
PRESET_BENCH_TESTS: tuple[str, ...] = ("heap-lift-a1", "hopper-flat", "drum-rolling", "silo-chute",
                                       "paper-mono-a1.1-mesh")
"""Presets of the bench-test and equipment scene kinds (issue 27): no paper values (the mesh channel's
figures are compared with paper-mono-a1.1's in docs/scenes.md)."""
SCHEMA_EXAMPLES[:] = [request.as_json() for request in PRESETS.values()]

_CASE_WORDS = {
    "monodisperse": "monodisperse spheres, R = 0.01 m",
    "polydisperse": "polydisperse spheres, R 5-15 mm",
}

PRESET_DESCRIPTIONS: dict[str, str] = {
    name: (f"Seed case a = {case.aspect_ratio}: {case.particle_count} {_CASE_WORDS[case.psd]} "
           f"(paper: {case.values_line()}).")
    for name, case in SEED_CASES.items()
}
PRESET_DESCRIPTIONS["paper-mono-a1.1-restitution"] = (
    f"paper-mono-a1.1 with its normal law as restitution e = {TABLE1_RESTITUTION:.4f} and collision time "
    f"t_c = {1e3 * TABLE1_COLLISION_TIME_S:.4f} ms of two grains (k_n within one double of 2e4 N/m, "
    f"gamma_n = 0.5 N s/m) (paper: {SEED_CASES['paper-mono-a1.1'].values_line()}).")
PRESET_DESCRIPTIONS["paper-mono-a1.1-hertz"] = (
    "paper-mono-a1.1's column under Hertz-Mindlin: E = 1e7 Pa (a reduced modulus), nu = 0.3, e = 0.5, "
    "mu_s = 0.5 for particle-particle and particle-wall, walls of the same material, the seed's rolling "
    "spring-dashpot-slider (k_r = 2e3 N/m, gamma_r = 0.1 N s/m, mu_r = 0.05), no torsion (not a seed case: "
    "the paper's values are for the linear law).")
PRESET_DESCRIPTIONS["heap-lift-a1"] = (
    "cylinder_lift: 450 of the seed's grains (R = 0.01 m) settled in a tube of R0 = 0.1 m (a about 1), the tube "
    "removed at once (Lube et al. 2004's fast lift); the heap's angle of repose, run-out radius and height.")
PRESET_DESCRIPTIONS["hopper-flat"] = (
    "hopper_discharge: a flat-bottomed cylindrical silo (D = 0.4 m) of 3000 of the seed's grains, circular outlet "
    "scene.hopper.outlet_diameter_m = 0.12 m (6 grain diameters); the mass flow rate beside Beverloo's.")
PRESET_DESCRIPTIONS["drum-rolling"] = (
    "rotating_drum: 300 of the seed's grains in a drum of D = 0.3 m, 0.1 m deep, at Fr = 0.003 (4.2 rpm, "
    "Mellmann's rolling regime) for 15 s, about one turn; the dynamic angle of repose and the drive torque.")
PRESET_DESCRIPTIONS["silo-chute"] = (
    "equipment: 3000 of the seed's grains in the shipped silo (D = 0.4 m, a 30-degree cone to a D = 0.12 m "
    "outlet), plugged while they settle, unplugged at t = 0 onto the shipped chute (25 degrees); the mass flow "
    "through the outlet and the chute's exit, the walls' loads, the chute's velocity field.")
PRESET_DESCRIPTIONS["paper-mono-a1.1-mesh"] = (
    "paper-mono-a1.1's column in the seed's channel built from the shipped STL mesh (and a rectangle gate "
    "removed at t = 0) instead of plane walls: the run-out along y (95% of the mass), the deposit's height "
    "along the channel.")
"""Preset name -> one line, with the seed paper's H and L (api_schemas.seed_reference)."""


def preset_names() -> list[str]:
    """Names of the built-in scenes, in the seed's order."""
    return list(PRESETS)


def get_preset(name: str) -> SimulationRequest:
    """The built-in scene `name`; KeyError naming the known presets otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}") from None


KIND_SCENES = (CylinderLiftScene, HopperDischargeScene, RotatingDrumScene, EquipmentScene)
_SCENES = TypeAdapter(AnyScene)


def _scene_block(request: Any) -> dict[str, Any] | None:
    """The scene block of a request (model or JSON body) as validated, nulls left out;
    None when it is not a valid scene."""
    from pydantic import ValidationError

    scene = getattr(request, "scene", None)
    if scene is None and isinstance(request, dict):
        scene = request.get("scene")
    if isinstance(scene, dict):
        try:
            scene = _SCENES.validate_python(scene)
        except (ValidationError, ValueError):
            return None
    if not isinstance(scene, (Scene, *KIND_SCENES)):
        return None
    return scene.model_dump(mode="json", exclude_none=True)


def matching_preset(request: Any) -> str | None:
    """The preset whose scene `request` runs unchanged (its scene block equals the
    preset's, defaults filled in), else None. Decided by content, never by a name: a
    preset with another seed, end time or outputs is still that preset's scene; a preset
    with one changed particle count is not."""
    scene = _scene_block(request)
    if scene is None:
        return None
    for name, preset in PRESETS.items():
        if scene == preset.scene.model_dump(mode="json", exclude_none=True):
            return name
    return None


def seed_case(request: Any) -> SeedCase | None:
    """The seed paper's reported values when `request` runs one of its four scenes."""
    name = matching_preset(request)
    return SEED_CASES.get(PRESET_VARIANTS.get(name, name)) if name is not None else None
