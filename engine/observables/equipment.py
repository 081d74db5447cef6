"""What a design review measures in the designer's own equipment (engine.scenes.equipment):
mass through planes, cell averages in boxes, the deposit's height over a grid.

Pure functions of particle arrays, sampled at the run's sample instants:

- A measuring plane through p with unit normal n counts a grain's mass m when its signed
  distance s = (x - p) . n changes sign between two samples: +m from s < 0 to s >= 0, -m
  back; with a radius R only where the grain is within R of p in the plane at the later
  sample. Between samples a grain moves less than a few diameters (the sample interval
  is short against the flow), so a crossing and a return within one interval is rare; the
  count is the net mass, what a load cell under the plane's outlet would weigh.
- A region's cells average over the samples in its window: the solid fraction
  phi = sum of the volumes of the grains whose centres are in the cell / cell volume (a
  centre binning, exact for cells much larger than a grain and noisy for cells near one
  grain; the column's Gaussian coarse-graining is engine.observables.fields), and the
  mass-weighted velocity sum m v / sum m.
- The deposit's height over a cell is the top z + r of the highest grain whose centre
  lies over it (NaN over an empty cell).
"""

from __future__ import annotations

import numpy as np


def signed_distance_m(position_m: np.ndarray, point_m, unit_normal) -> np.ndarray:
    return (np.asarray(position_m) - np.asarray(point_m)) @ np.asarray(unit_normal)


def crossed_mass_kg(before_m: np.ndarray, after_m: np.ndarray, mass_kg: np.ndarray,
                    inside: np.ndarray | None = None) -> tuple[float, float]:
    """(mass crossed along +n, mass crossed against it) between two signed distances; NaN
    before (a grain not yet, or no longer, counted) counts nothing."""
    valid = np.isfinite(before_m) & np.isfinite(after_m)
    if inside is not None:
        valid &= inside
    forward = valid & (before_m < 0.0) & (after_m >= 0.0)
    back = valid & (before_m >= 0.0) & (after_m < 0.0)
    return float(mass_kg[forward].sum()), float(mass_kg[back].sum())


def within_disc(position_m: np.ndarray, point_m, unit_normal, radius_m: float | None,
                signed_m: np.ndarray) -> np.ndarray | None:
    """Which grains lie within radius_m of the plane's point, measured in the plane (None:
    no radius, the whole plane counts)."""
    if radius_m is None:
        return None
    offset = np.asarray(position_m) - np.asarray(point_m) - signed_m[:, None] * np.asarray(unit_normal)[None, :]
    return np.einsum("ij,ij->i", offset, offset) <= radius_m * radius_m


class CellAverages:
    """Running sums of a box's cells over samples (see the module docstring)."""

    def __init__(self, low_m, high_m, cells):
        self.low = np.asarray(low_m, dtype=np.float64)
        self.high = np.asarray(high_m, dtype=np.float64)
        self.cells = np.asarray(cells, dtype=np.int64)
        self.size = (self.high - self.low) / self.cells
        n = int(np.prod(self.cells))
        self.volume = np.zeros(n)
        self.mass = np.zeros(n)
        self.momentum = np.zeros((n, 3))
        self.samples = 0

    def add(self, position_m: np.ndarray, velocity_m_s: np.ndarray, radius_m: np.ndarray, mass_kg: np.ndarray) -> None:
        inside = np.all((position_m >= self.low) & (position_m < self.high), axis=1)
        ijk = np.minimum(((position_m[inside] - self.low) / self.size).astype(np.int64), self.cells - 1)
        flat = np.ravel_multi_index(ijk.T, self.cells)
        n = len(self.volume)
        self.volume += np.bincount(flat, weights=4.0 / 3.0 * np.pi * radius_m[inside] ** 3, minlength=n)
        m = mass_kg[inside]
        self.mass += np.bincount(flat, weights=m, minlength=n)
        for k in range(3):
            self.momentum[:, k] += np.bincount(flat, weights=m * velocity_m_s[inside, k], minlength=n)
        self.samples += 1

    def solid_fraction(self) -> np.ndarray:
        """(nx, ny, nz): the mean solid fraction of each cell (zeros before any sample)."""
        cell = float(np.prod(self.size))
        return (self.volume / (max(self.samples, 1) * cell)).reshape(tuple(self.cells))

    def velocity_m_s(self) -> np.ndarray:
        """(nx, ny, nz, 3): the mass-weighted mean velocity of each cell (NaN where no grain came)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            v = self.momentum / self.mass[:, None]
        v[self.mass == 0.0] = np.nan
        return v.reshape((*self.cells, 3))

    def summary(self) -> dict:
        phi = self.solid_fraction()
        v = self.velocity_m_s()
        speed = np.linalg.norm(v, axis=-1)
        total = float(self.mass.sum())
        mean_v = (self.momentum.sum(axis=0) / total).tolist() if total > 0.0 else None
        return {"samples": self.samples, "mean_solid_fraction": float(phi.mean()) if self.samples else None,
                "max_solid_fraction": float(phi.max()) if self.samples else None,
                "mean_velocity_m_s": mean_v,
                "max_cell_speed_m_s": float(np.nanmax(speed)) if np.isfinite(speed).any() else None}


def deposit_height_m(position_m: np.ndarray, radius_m: np.ndarray, x_m, y_m, cells) -> np.ndarray:
    """(nx, ny): the top of the highest grain over each cell of the grid, NaN over none."""
    nx, ny = int(cells[0]), int(cells[1])
    fx = (position_m[:, 0] - x_m[0]) / (x_m[1] - x_m[0]) * nx
    fy = (position_m[:, 1] - y_m[0]) / (y_m[1] - y_m[0]) * ny
    inside = (fx >= 0.0) & (fx < nx) & (fy >= 0.0) & (fy < ny)
    flat = fx[inside].astype(np.int64) * ny + fy[inside].astype(np.int64)
    top = position_m[inside, 2] + radius_m[inside]
    height = np.full(nx * ny, -np.inf)
    np.maximum.at(height, flat, top)
    height[~np.isfinite(height)] = np.nan
    return height.reshape(nx, ny)
