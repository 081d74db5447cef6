"""The meshes shipped with runout (`{"type": "builtin", "name": ...}` in an equipment wall),
as binary STL files in metres beside this module, and the code that made them.

`silo-chute/silo`: a cylindrical silo (faces at R = 0.2 m, up to z = 0.65 m) on a conical
hopper of 30 degrees half angle down to a circular outlet of D = 0.12 m at z = 0 (64 faces
around). `silo-chute/chute`: an open trough 0.24 m wide below the outlet, its floor
falling at 25 degrees along +y over 1 m, with side walls and a back wall 0.15 m high.

`paper-channel/channel`: the seed paper's channel (2.15 x 0.15 x 0.35 m: floor, side, back
and end walls, no gate), the paper-mono-a1.1-mesh preset's.

`python -m runout.geometries` writes the files again; a test checks that the shipped files
are what this code makes and that api_schemas.geometry.BUILTIN_GEOMETRIES describes them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from engine.mesh import MeshWall, cone, cylinder, rectangle

HERE = Path(__file__).resolve().parent
SEGMENTS = 64
SILO_RADIUS_M = 0.2
OUTLET_DIAMETER_M = 0.12
HALF_ANGLE_DEG = 30.0
SILO_TOP_M = 0.65
CONE_TOP_M = (SILO_RADIUS_M - 0.5 * OUTLET_DIAMETER_M) / math.tan(math.radians(HALF_ANGLE_DEG))
CHUTE_WIDTH_M, CHUTE_LENGTH_M, CHUTE_SLOPE_DEG, CHUTE_WALL_M = 0.24, 1.0, 25.0, 0.15
CHUTE_START = (-0.15, -0.12)  # y, z of the chute floor's upper end


def _joined(name: str, parts: list[MeshWall]) -> MeshWall:
    vertices, triangles, base = [], [], 0
    for part in parts:
        vertices.append(np.asarray(part.vertices_m))
        triangles.append(np.asarray(part.triangles) + base)
        base += len(part.vertices_m)
    return MeshWall(name, np.concatenate(vertices), np.concatenate(triangles))


def _vertex_radius(face_radius_m: float) -> float:
    return face_radius_m / math.cos(math.pi / SEGMENTS)


def silo() -> MeshWall:
    r_out, r = _vertex_radius(0.5 * OUTLET_DIAMETER_M), _vertex_radius(SILO_RADIUS_M)
    return _joined("silo", [cone("hopper", r_out, 0.0, r, CONE_TOP_M, segments=SEGMENTS),
                            cylinder("shell", r, CONE_TOP_M, SILO_TOP_M, segments=SEGMENTS)])


def chute() -> MeshWall:
    y0, z0 = CHUTE_START
    w = CHUTE_WIDTH_M
    run = (0.0, CHUTE_LENGTH_M, -CHUTE_LENGTH_M * math.tan(math.radians(CHUTE_SLOPE_DEG)))
    up = (0.0, 0.0, CHUTE_WALL_M)
    return _joined("chute", [rectangle("floor", (-0.5 * w, y0, z0), (w, 0.0, 0.0), run),
                             rectangle("left", (-0.5 * w, y0, z0), run, up),
                             rectangle("right", (0.5 * w, y0, z0), run, up),
                             rectangle("back", (-0.5 * w, y0, z0), (w, 0.0, 0.0), up)])


#: the seed paper's channel (docs/validation.md): 2.15 m long, 0.15 m wide, 0.35 m high
CHANNEL_LENGTH_M, CHANNEL_WIDTH_M, CHANNEL_HEIGHT_M = 2.15, 0.15, 0.35


def paper_channel() -> MeshWall:
    """The seed's channel as the plane walls of engine.walls.channel_walls stand, cut to its
    length, width and height: floor, two side walls, back and end walls (no gate)."""
    L, W, H = CHANNEL_LENGTH_M, CHANNEL_WIDTH_M, CHANNEL_HEIGHT_M
    return _joined("channel", [rectangle("floor", (0.0, 0.0, 0.0), (W, 0.0, 0.0), (0.0, L, 0.0)),
                               rectangle("side_left", (0.0, 0.0, 0.0), (0.0, L, 0.0), (0.0, 0.0, H)),
                               rectangle("side_right", (W, 0.0, 0.0), (0.0, L, 0.0), (0.0, 0.0, H)),
                               rectangle("back", (0.0, 0.0, 0.0), (W, 0.0, 0.0), (0.0, 0.0, H)),
                               rectangle("end", (0.0, L, 0.0), (W, 0.0, 0.0), (0.0, 0.0, H))])


BUILDERS = {"silo-chute/silo": silo, "silo-chute/chute": chute, "paper-channel/channel": paper_channel}


def path_of(name: str) -> Path:
    return HERE / f"{name}.stl"


def stl_bytes(name: str) -> bytes:
    """The canonical binary STL of a builtin mesh as this code makes it."""
    from engine.stl import from_corners

    mesh = BUILDERS[name]()
    return from_corners(mesh.corners().reshape(-1, 3, 3)).to_stl_bytes()


def write_all() -> list[Path]:
    written = []
    for name in BUILDERS:
        path = path_of(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(stl_bytes(name))
        written.append(path)
    return written
