"""Stored geometries named by a submission (`scene.walls[i].geometry` of an equipment scene,
`{"type": "stored", "ref": "<geometry id>"}`): checked at submission against the caller's
geometries, and recorded (`record`: name, triangle count, bounding box, sha256) before the
body is validated (service.strict), so the run reads the very mesh that was asked for and
the stored request says which it was. Unknown and someone else's are one 422."""

from __future__ import annotations

from typing import Any

from .material_refs import rewrite_scenes
from .problems import validation_problem
from .store import JobStore, parse_job_id

RECORD_KEYS = ("name", "triangle_count", "bounding_box_m", "sha256")


def _ref_problem(field: str, ref: Any, why: str):
    return validation_problem([{"field": field, "in": "body", "type": "geometry_ref", "message": why,
                                "value": ref if isinstance(ref, str) else None}])


def _resolve_scene(scene: dict, where: str, lookup) -> dict:
    walls = scene.get("walls") if scene.get("kind") == "equipment" else None
    if not isinstance(walls, list):
        return scene
    resolved = None
    for i, wall in enumerate(walls):
        geometry = wall.get("geometry") if isinstance(wall, dict) else None
        if not isinstance(geometry, dict) or geometry.get("type") != "stored":
            continue
        field = f"{where}.walls[{i}].geometry.ref"
        ref = geometry.get("ref")
        if not isinstance(ref, str) or parse_job_id(ref) is None:
            raise _ref_problem(field, ref, "a geometry id (a UUID4, as POST /v1/geometries returned it)")
        stored = lookup(parse_job_id(ref))
        if stored is None:
            raise _ref_problem(field, ref, f"no geometry {ref!r} for this API key")
        record = {"id": stored.id, **{k: stored.body[k] for k in RECORD_KEYS if k in stored.body}}
        resolved = list(walls) if resolved is None else resolved
        resolved[i] = {**wall, "geometry": {**geometry, "ref": stored.id, "record": record}}
    return scene if resolved is None else {**scene, "walls": resolved}


def resolve_geometry_refs(body: Any, store: JobStore, tenant: str) -> Any:
    """The parsed body with every stored geometry of its equipment scenes recorded (see above)."""
    lookup = lambda geometry_id: store.get_geometry(geometry_id, tenant)  # noqa: E731
    return rewrite_scenes(body, lambda scene, where: _resolve_scene(scene, where, lookup))
