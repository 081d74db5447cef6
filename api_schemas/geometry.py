"""Equipment geometry (issue 27, section 2): triangle meshes stored by the service, per tenant.

`POST /v1/geometries` takes an STL file as a multipart upload (`file`, with the form fields
of GeometryUpload), as base64 in JSON (GeometryBase64Request), or a small mesh inline
(GeometryInlineRequest). STL carries no unit, so every form states `units`; the service
keeps the mesh in metres (a canonical binary STL) and answers a GeometryResource.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .base import RequestModel, ResultModel
from .errors import Problem, raise_problems
from .limits import Range

Units = Literal["m", "mm", "cm", "in"]
UNIT_FACTORS_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254}  # engine.stl.UNITS_M, checked by a test

GEOMETRY_TRIANGLES = Range(1, 200_000, "triangles")
INLINE_TRIANGLES = Range(1, 5000, "triangles")
INLINE_VERTICES = Range(3, 15_000, "vertices")  # three a triangle at most: nothing is lost by the bound
GEOMETRY_EXTENT_M = Range(0.0, 20.0, "m")  # each edge of the bounding box, in metres

UNITS_DESCRIPTION = ("The length unit of the coordinates (STL files carry none): m, mm, cm or in (1, 1e-3, "
                     "1e-2, 0.0254 m). The service stores the mesh in metres.")
MESH_RULES = (f"At most {int(GEOMETRY_TRIANGLES.high)} triangles; every coordinate finite; no degenerate "
              "triangle (a repeated vertex, or an area below 1e-12 of the bounding box's diagonal squared); "
              f"every edge of the bounding box at most {GEOMETRY_EXTENT_M.high:g} m once scaled to metres.")


class GeometryFields(RequestModel):
    """What every form of the POST states beside the mesh."""

    name: str = Field(min_length=1, max_length=100, description="The geometry's name (1 to 100 characters; not "
                      "unique: the id names a geometry).")
    units: Units = Field(description=UNITS_DESCRIPTION)


class GeometryUpload(GeometryFields):
    """The text fields of the multipart form of `POST /v1/geometries` (its `file` is the STL)."""

    cross_field_rules = (MESH_RULES,)


class GeometryBase64Request(GeometryFields):
    """`POST /v1/geometries` as JSON: an STL file (binary or ASCII), base64-encoded."""

    stl_base64: str = Field(min_length=1, description="The STL file's bytes, base64 (RFC 4648, with padding).")
    cross_field_rules = (MESH_RULES,)


Vertex = Annotated[list[float], Field(min_length=3, max_length=3, description="x, y, z in `units`.")]
Triangle = Annotated[list[Annotated[int, Field(ge=0)]], Field(
    min_length=3, max_length=3, description="Three indices into `vertices`; the winding gives the normal.")]


class GeometryInlineRequest(GeometryFields):
    """`POST /v1/geometries` as JSON for a small mesh: vertices and triangles inline."""

    vertices: list[Vertex] = Field(min_length=int(INLINE_VERTICES.low), max_length=int(INLINE_VERTICES.high),
                                   description=f"Points, at most {int(INLINE_VERTICES.high)}; equal points are "
                                   "merged and unused ones dropped.")
    triangles: list[Triangle] = Field(min_length=int(INLINE_TRIANGLES.low), max_length=int(INLINE_TRIANGLES.high),
                                      description=f"At most {int(INLINE_TRIANGLES.high)} triangles inline; "
                                      "upload an STL file for more.")
    cross_field_rules = ("Every index of `triangles` names one of `vertices` (below their count).", MESH_RULES)

    @model_validator(mode="after")
    def _indices_name_vertices(self) -> "GeometryInlineRequest":
        count = len(self.vertices)
        problems = [Problem(("triangles", i, k), "vertex_index", f"vertex index {index} is out of range: "
                            f"{count} vertices (0 to {count - 1})", index)
                    for i, triangle in enumerate(self.triangles) for k, index in enumerate(triangle) if index >= count]
        raise_problems("GeometryInlineRequest", problems[:20])
        return self


class BoundingBox(ResultModel):
    min: list[float] = Field(min_length=3, max_length=3, description="Lowest x, y, z (m).")
    max: list[float] = Field(min_length=3, max_length=3, description="Highest x, y, z (m).")


class GeometryLinks(ResultModel):
    self: str
    stl: str = Field(description="The stored mesh as a binary STL in metres (model/stl).")


class GeometryResource(ResultModel):
    """A stored geometry: the mesh as the service keeps it (merged vertices, metres)."""

    id: str = Field(json_schema_extra={"format": "uuid"})
    name: str
    units: Units = Field(description="The units the mesh was given in (the stored mesh is in metres).")
    triangle_count: int
    vertex_count: int = Field(description="Distinct points: corners shared by triangles count once.")
    bounding_box_m: BoundingBox
    area_m2: float = Field(description="Sum of the triangles' areas.")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="SHA-256 of the stored binary STL (links.stl).")
    created_at: str = Field(json_schema_extra={"format": "date-time"})
    links: GeometryLinks


class GeometryPageLinks(ResultModel):
    next: str | None = Field(description="The next page, or null on the last.")


class GeometryList(ResultModel):
    items: list[GeometryResource]
    next_cursor: str | None = Field(description="Pass as `cursor` for the next page; null on the last.")
    links: GeometryPageLinks


def unit_factor(units: str) -> float:
    return UNIT_FACTORS_M[units]


def inline_mesh_problems(vertices: list, triangles: list, units: str, at: tuple = ()) -> list[Problem]:
    """An inline mesh's indices in range, no triangle with a repeated vertex or no area (the
    run checks the mesh again as engine.stl.mesh_problems does)."""
    count = len(vertices)
    problems = [Problem((*at, "triangles", i, k), "vertex_index", f"vertex index {index} is out of range: "
                        f"{count} vertices (0 to {count - 1})", index)
                for i, triangle in enumerate(triangles) for k, index in enumerate(triangle)
                if not 0 <= index < count]
    if problems:
        return problems[:20]
    s = unit_factor(units)
    for i, (a, b, c) in enumerate(triangles):
        u = [(vertices[b][k] - vertices[a][k]) * s for k in range(3)]
        v = [(vertices[c][k] - vertices[a][k]) * s for k in range(3)]
        n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        if len({a, b, c}) < 3 or (n[0] ** 2 + n[1] ** 2 + n[2] ** 2) == 0.0:
            problems.append(Problem((*at, "triangles", i), "degenerate", f"triangle {i} has no area (a repeated "
                                    "vertex, or three points on a line)", [a, b, c]))
    return problems[:20]


#: The meshes shipped with runout (runout/geometries/<name>.stl, binary, metres): name ->
#: bounding box and triangle count, checked against the files by a test; made by
#: benchmarks/make_builtin_geometries.py.
BUILTIN_GEOMETRIES: dict[str, dict] = {
    "silo-chute/silo": {"min": [-0.200241, -0.200241, 0.0], "max": [0.200241, 0.200241, 0.65], "triangles": 256,
                        "description": "a cylindrical silo (R = 0.2 m) on a 30-degree conical hopper to a D = 0.12 m "
                                       "outlet at z = 0"},
    "silo-chute/chute": {"min": [-0.12, -0.15, -0.586308], "max": [0.12, 0.85, 0.03], "triangles": 8,
                         "description": "an open trough 0.24 m wide falling at 25 degrees along +y below the outlet"},
    "paper-channel/channel": {"min": [0.0, 0.0, 0.0], "max": [0.15, 2.15, 0.35], "triangles": 10,
                              "description": "the seed paper's channel, 2.15 x 0.15 x 0.35 m, without its gate"},
}
