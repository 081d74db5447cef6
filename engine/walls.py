"""Planar, axis-aligned walls of the channel; each pushes along its normal into the domain."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Wall:
    """The plane coordinate[axis] = position_m; the normal is sign * e_axis."""

    name: str
    axis: int
    position_m: float
    sign: float  # +1: particles live at coordinate > position; -1: below

    def distance_m(self, position_m: np.ndarray) -> np.ndarray:
        """Signed distance of points from the plane, positive on the particles' side."""
        return self.sign * (position_m[..., self.axis] - self.position_m)


def channel_walls(length_m: float, width_m: float, reservoir_length_m: float | None) -> list[Wall]:
    """Floor, two side walls, back and end wall, and the gate when a reservoir is closed."""
    walls = [
        Wall("floor", 2, 0.0, +1.0),
        Wall("side_left", 0, 0.0, +1.0),
        Wall("side_right", 0, width_m, -1.0),
        Wall("back", 1, 0.0, +1.0),
        Wall("end", 1, length_m, -1.0),
    ]
    if reservoir_length_m is not None:
        walls.append(Wall("gate", 1, reservoir_length_m, -1.0))
    return walls


def wall_arrays(walls: list[Wall]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(axis int64, position float64, sign float64) as the kernels read them."""
    return (np.array([w.axis for w in walls], dtype=np.int64),
            np.array([w.position_m for w in walls], dtype=np.float64),
            np.array([w.sign for w in walls], dtype=np.float64))
