"""An equipment wall's mesh from what the request names (api_schemas.equipment): a shipped
STL (runout/geometries), a stored geometry (read through the lookup the worker installs:
the service's store, per tenant), a mesh inline, or a primitive meshed by engine.mesh.

A stored geometry is read when the run starts and must still be the one recorded at
submission (its sha256): one deleted or changed since fails the run with a clear reason,
so an answer never comes from a mesh other than the one asked for.
"""

from __future__ import annotations

import hashlib
import math
from typing import Callable

import numpy as np

from engine import mesh as primitives
from engine import stl
from engine.mesh import MeshWall

from .geometries import path_of

#: geometry id -> the stored canonical STL (None: not there for this tenant)
StoredLookup = Callable[[str], "bytes | None"]
_stored_lookup: StoredLookup | None = None


class GeometryUnavailable(ValueError):
    """The request's stored geometry cannot be read as it was submitted."""


def use_stored_lookup(lookup: StoredLookup | None) -> None:
    """Where stored geometries are read from (the worker sets its store's, per job)."""
    global _stored_lookup
    _stored_lookup = lookup


def _from_stl(data: bytes, name: str) -> MeshWall:
    mesh = stl.read_stl(data, "m", max_triangles=None)
    return MeshWall(name, np.array(mesh.vertices_m), np.array(mesh.triangles))


def _stored(geometry, name: str, where: str) -> MeshWall:
    if _stored_lookup is None:
        raise GeometryUnavailable(f"{where}.ref = {geometry.ref!r}: a stored geometry is read through the service "
                                  "(POST /v1/simulations); a local run takes a builtin, inline or primitive geometry")
    data = _stored_lookup(geometry.ref)
    if data is None:
        raise GeometryUnavailable(f"{where}.ref = {geometry.ref!r}: the geometry is no longer stored (deleted after "
                                  "the job was submitted)")
    expected = (geometry.record or {}).get("sha256")
    if expected is not None and hashlib.sha256(data).hexdigest() != expected:
        raise GeometryUnavailable(f"{where}.ref = {geometry.ref!r}: the stored mesh is not the one recorded at "
                                  "submission")
    return _from_stl(data, name)


def _vertex_radius(face_radius_m: float, segments: int) -> float:
    """Primitives are given by the radius their faces stand at (the grains meet the faces)."""
    return face_radius_m / math.cos(math.pi / segments)


def wall_mesh(wall, where: str = "scene.walls[]") -> MeshWall:
    """The wall's triangles where it stands before the release (offset applied), static."""
    g = wall.geometry
    name = wall.name
    kind = g.type
    if kind == "stored":
        mesh = _stored(g, name, f"{where}.geometry")
    elif kind == "builtin":
        mesh = _from_stl(path_of(g.name).read_bytes(), name)
    elif kind == "inline":
        triangle_mesh = stl.TriangleMesh.from_arrays(g.vertices, g.triangles, g.units)
        problems = stl.mesh_problems(triangle_mesh)
        if problems:
            raise GeometryUnavailable(f"{where}.geometry: " + "; ".join(p.message for p in problems))
        mesh = MeshWall(name, np.array(triangle_mesh.vertices_m), np.array(triangle_mesh.triangles))
    elif kind == "rectangle":
        mesh = primitives.rectangle(name, g.corner_m, g.edge_a_m, g.edge_b_m)
    elif kind == "box":
        mesh = primitives.box(name, g.low_m, g.high_m, open_top=g.open_top)
    elif kind == "cylinder":
        mesh = primitives.cylinder(name, _vertex_radius(g.radius_m, g.segments), g.z0_m, g.z1_m,
                                   centre_xy=tuple(g.centre_xy_m), segments=g.segments)
    elif kind == "cone":
        mesh = primitives.cone(name, _vertex_radius(g.radius0_m, g.segments), g.z0_m,
                               _vertex_radius(g.radius1_m, g.segments), g.z1_m, centre_xy=tuple(g.centre_xy_m),
                               segments=g.segments)
    elif kind == "disc":
        mesh = primitives.disc(name, _vertex_radius(g.radius_m, g.segments), g.z_m, centre_xy=tuple(g.centre_xy_m),
                               hole_m=_vertex_radius(g.hole_m, g.segments) if g.hole_m else 0.0,
                               segments=g.segments)
    else:  # the schema's union has no other member
        raise ValueError(f"unknown geometry type {kind!r}")
    offset = np.asarray(wall.offset_m, dtype=np.float64)
    return MeshWall(name, np.asarray(mesh.vertices_m, dtype=np.float64) + offset, np.asarray(mesh.triangles))
