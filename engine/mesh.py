"""Triangle-mesh walls and their rigid motion, as the kernels read them (template/mesh.py).

A mesh wall is a set of triangles that pushes grains away on either side (two-sided: an
open sheet such as a chute works, and a closed vessel needs no orientation). Primitives
(a finite rectangle, a cylinder, a cone, a box) are meshed here; an STL file is read by
engine.stl. Motion is rigid: a velocity and an angular velocity about a centre, on during
[t_on, t_off] of simulated time (the lifted cylinder, the drum, a sliding gate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

MOTION_WIDTH = 11  # v (3), w (3), centre (3), t_on, t_off


@dataclass(frozen=True)
class RigidMotion:
    """x(t) = c + v s + R(w s)(x_ref - c), s the time the motion has been on."""

    velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_velocity_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_s: float = 0.0  # finite: the displacement is v (clamp(t, start, stop) - start)
    stop_s: float = math.inf

    @property
    def moves(self) -> bool:
        return any(self.velocity_m_s) or any(self.angular_velocity_rad_s)

    def row(self) -> np.ndarray:
        return np.array([*self.velocity_m_s, *self.angular_velocity_rad_s, *self.centre_m,
                         self.start_s, self.stop_s], dtype=np.float64)


STATIC = RigidMotion()


@dataclass(frozen=True)
class MeshWall:
    """Named triangles (vertex indices into vertices_m) and how they move."""

    name: str
    vertices_m: np.ndarray  # (V, 3)
    triangles: np.ndarray  # (T, 3) int
    motion: RigidMotion = field(default=STATIC)
    law: object | None = None  # its own contact law (engine.contact); None: the scene's wall law

    def corners(self) -> np.ndarray:
        """(T, 9): each triangle's vertices a, b, c."""
        v = np.asarray(self.vertices_m, dtype=np.float64)
        return v[np.asarray(self.triangles, dtype=np.int64)].reshape(-1, 9)

    def speed_bound_m_s(self) -> float:
        """The fastest any point of the mesh moves: |v| + |w| max |x - c|."""
        if not self.motion.moves:
            return 0.0
        reach = float(np.max(np.linalg.norm(np.asarray(self.vertices_m) - np.asarray(self.motion.centre_m), axis=1)))
        return float(np.linalg.norm(self.motion.velocity_m_s)
                     + np.linalg.norm(self.motion.angular_velocity_rad_s) * reach)

    def with_motion(self, motion: RigidMotion) -> MeshWall:
        return MeshWall(self.name, self.vertices_m, self.triangles, motion, self.law)

    def with_law(self, law) -> MeshWall:
        return MeshWall(self.name, self.vertices_m, self.triangles, self.motion, law)


class MeshState:
    """The kernels' mesh tuple for a list of meshes (template/mesh.py's docstring says
    what each array holds); an empty one for a scene without meshes, so that every variant
    has the same signature."""

    def __init__(self, meshes: list[MeshWall], n_particles: int, slots: int, row: int, block: int,
                 compiled: bool | None = None, law_rows: np.ndarray | None = None):
        self.meshes = list(meshes)
        self.names = [m.name for m in self.meshes]
        corners = [m.corners() for m in self.meshes]
        self.tri_ref = np.concatenate(corners) if corners else np.zeros((0, 9))
        self.tri = self.tri_ref.copy()
        self.tri_mesh = np.concatenate([np.full(len(c), k, dtype=np.int64) for k, c in enumerate(corners)]) \
            if corners else np.zeros(0, dtype=np.int64)
        self.motion = (np.stack([m.motion.row() for m in self.meshes]) if self.meshes
                       else np.zeros((0, MOTION_WIDTH)))
        moving = any(m.motion.moves for m in self.meshes)
        speed = max((m.speed_bound_m_s() for m in self.meshes), default=0.0)
        self.clock = np.array([0.0, 0.0, 1.0 if moving else 0.0, speed])
        compiled = bool(self.meshes) if compiled is None else compiled  # a MESH kernel reads every row
        self.ml_start = np.zeros(n_particles + 1, dtype=np.int64)
        self.ml_t = np.zeros(max(64, 4 * n_particles) if compiled else 0, dtype=np.int64)
        self.mhist = np.zeros((n_particles if compiled else 0, slots, row))
        blocks = max(1, (n_particles + block - 1) // block)
        self.load = np.zeros((blocks, len(self.meshes), 6))
        self.mlaw = np.zeros((len(self.meshes), 0)) if law_rows is None else np.asarray(law_rows, dtype=np.float64)

    @property
    def moving(self) -> bool:
        return bool(self.clock[2])

    def arrays(self) -> tuple:
        mlaw = self.__dict__.get("mlaw")  # a state pickled before meshes had laws: none of its meshes
        if mlaw is None:
            mlaw = self.mlaw = np.zeros((len(self.meshes), 0))
        return (self.tri_ref, self.tri, self.tri_mesh, self.motion, self.clock, self.ml_start,
                self.ml_t, self.mhist, self.load, mlaw)

    def grow_list(self) -> None:
        self.ml_t = np.zeros(2 * len(self.ml_t), dtype=np.int64)

    def impulse(self) -> np.ndarray:
        """(meshes, 6): the impulse of force (N s) and torque about each centre (N m s) on
        each mesh since the last reset_load."""
        return self.load.sum(axis=0)

    def reset_load(self) -> None:
        self.load[:] = 0.0


def rectangle(name: str, corner_m, edge_a_m, edge_b_m, motion: RigidMotion = STATIC) -> MeshWall:
    """The parallelogram corner + s a + t b, s and t in [0, 1], as two triangles."""
    o, a, b = (np.asarray(x, dtype=np.float64) for x in (corner_m, edge_a_m, edge_b_m))
    vertices = np.stack([o, o + a, o + a + b, o + b])
    return MeshWall(name, vertices, np.array([[0, 1, 2], [0, 2, 3]]), motion)


def box(name: str, low_m, high_m, *, open_top: bool = True, motion: RigidMotion = STATIC) -> MeshWall:
    """The faces of an axis-aligned box (the top left out when open_top), two triangles each."""
    lo, hi = np.asarray(low_m, float), np.asarray(high_m, float)
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])])
    quads = [(0, 1, 3, 2), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    if not open_top:
        quads.append((4, 5, 7, 6))
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return MeshWall(name, v, np.array(tris), motion)


def _revolution(name, radii_z, segments, centre_xy, motion) -> MeshWall:
    """A surface of revolution about the vertical axis through centre_xy: rings of
    (radius, z), each ring `segments` vertices (a ring of radius 0 is one vertex)."""
    cx, cy = centre_xy
    phi = 2.0 * np.pi * np.arange(segments) / segments
    vertices, rings = [], []
    for r, z in radii_z:
        if r == 0.0:
            rings.append([len(vertices)] * segments)
            vertices.append((cx, cy, z))
        else:
            rings.append(list(range(len(vertices), len(vertices) + segments)))
            vertices.extend((cx + r * math.cos(p), cy + r * math.sin(p), z) for p in phi)
    tris = []
    for lower, upper in zip(rings[:-1], rings[1:]):
        for k in range(segments):
            a, b = lower[k], lower[(k + 1) % segments]
            c, d = upper[(k + 1) % segments], upper[k]
            for t in ((a, b, c), (a, c, d)):
                if len(set(t)) == 3:
                    tris.append(t)
    return MeshWall(name, np.array(vertices, dtype=np.float64), np.array(tris, dtype=np.int64), motion)


def cylinder(name: str, radius_m: float, z0_m: float, z1_m: float, *, centre_xy=(0.0, 0.0),
             segments: int = 48, motion: RigidMotion = STATIC) -> MeshWall:
    """The side of a vertical cylinder (no caps), a prism of `segments` faces: its inscribed
    radius is radius_m cos(pi/segments) (0.2% less at 48)."""
    return _revolution(name, [(radius_m, z0_m), (radius_m, z1_m)], segments, centre_xy, motion)


def cone(name: str, radius0_m: float, z0_m: float, radius1_m: float, z1_m: float, *,
         centre_xy=(0.0, 0.0), segments: int = 48, motion: RigidMotion = STATIC) -> MeshWall:
    """The side of a vertical frustum from radius0 at z0 to radius1 at z1 (a radius may be 0)."""
    return _revolution(name, [(radius0_m, z0_m), (radius1_m, z1_m)], segments, centre_xy, motion)


def disc(name: str, radius_m: float, z_m: float, *, centre_xy=(0.0, 0.0), hole_m: float = 0.0,
         segments: int = 48, motion: RigidMotion = STATIC) -> MeshWall:
    """A horizontal disc, or annulus when hole_m > 0 (a flat silo bottom with its outlet)."""
    return _revolution(name, [(hole_m, z_m), (radius_m, z_m)], segments, centre_xy, motion)
