"""Peak velocities of the coarse-grained field over space and time (the seed's Table 2).

Only grid nodes whose density exceeds a threshold take part: the velocity of a node at
the kernel's tail is the ratio of two vanishing sums and follows a single grain, so it is
noise, not flow. A sensible threshold is 10% of the bulk density of the packing
(`bulk_density_threshold_kg_m3`); below it a node holds less than a tenth of a packed
grain layer's mass.
"""

from __future__ import annotations

import math

import numpy as np


BULK_SOLID_FRACTION = 0.6
"""Solid fraction of the bulk (a random packing) behind the peak table's density mask."""
MASK_FRACTION_OF_BULK = 0.1
"""The peak table's mask: nodes denser than this fraction of the bulk density."""


def bulk_density_threshold_kg_m3(
    particle_density_kg_m3: float, solid_fraction: float = BULK_SOLID_FRACTION,
    fraction_of_bulk: float = MASK_FRACTION_OF_BULK
) -> float:
    """fraction_of_bulk x solid_fraction x particle density (default 10% of a 0.6 packing)."""
    return fraction_of_bulk * solid_fraction * particle_density_kg_m3


def peak_table(
    times_s: np.ndarray,
    y_m: np.ndarray,
    z_m: np.ndarray,
    vy_series: np.ndarray,
    vz_series: np.ndarray,
    density_series: np.ndarray,
    min_density_kg_m3: float,
) -> dict:
    """The largest v_y and the most negative v_z where density > min_density_kg_m3.

    Series are shaped (T, Nz, Ny) on the nodes z_m x y_m at times_s. Returns
    {"vy": {"value_m_s", "time_s", "y_m", "z_m"}, "vz": {...}} of plain floats; all NaN
    when no node is dense enough. Ties go to the earliest time, then lowest z, then y.
    """
    times = np.asarray(times_s, dtype=np.float64)
    shape = (times.size, np.size(z_m), np.size(y_m))
    named = (("vy_series", vy_series), ("vz_series", vz_series), ("density_series", density_series))
    for name, series in named:
        if np.shape(series) != shape:
            raise ValueError(f"{name} must be shaped (T, Nz, Ny) = {shape}, got {np.shape(series)}")
    tracker = PeakTracker(y_m, z_m, min_density_kg_m3)
    for t in range(times.size):
        tracker.add(float(times[t]), density_series[t], vy_series[t], vz_series[t])
    return tracker.table()


class PeakTracker:
    """The peak table kept frame by frame, so a run never holds more than one field frame.

    Adding the frames of a series in time order gives exactly `peak_table` of the whole
    series: a later frame replaces a peak only when strictly larger (earliest time wins),
    and within a frame the first node in (z, y) order wins, as argmax over (T, Nz, Ny).
    """

    def __init__(self, y_m: np.ndarray, z_m: np.ndarray, min_density_kg_m3: float):
        self.y = np.asarray(y_m, dtype=np.float64)
        self.z = np.asarray(z_m, dtype=np.float64)
        self.min_density_kg_m3 = float(min_density_kg_m3)
        self._best = {"vy": (-math.inf, _UNDEFINED), "vz": (-math.inf, _UNDEFINED)}
        self.max_density_kg_m3 = math.nan  # over every frame added, for plot scales

    def add(self, time_s: float, density: np.ndarray, vy: np.ndarray, vz: np.ndarray) -> None:
        density = np.asarray(density, dtype=np.float64)
        dense = density > self.min_density_kg_m3
        for name, series, sign in (("vy", vy, 1.0), ("vz", vz, -1.0)):
            series = np.asarray(series, dtype=np.float64)
            candidate = np.where(dense & np.isfinite(series), sign * series, -np.inf)
            flat = int(np.argmax(candidate))
            score = float(candidate.flat[flat])
            if score > self._best[name][0]:
                k, j = np.unravel_index(flat, series.shape)
                self._best[name] = (score, {"value_m_s": float(series[k, j]), "time_s": float(time_s),
                                            "y_m": float(self.y[j]), "z_m": float(self.z[k])})
        if np.any(np.isfinite(density)):
            top = float(np.nanmax(density))
            self.max_density_kg_m3 = top if math.isnan(self.max_density_kg_m3) else max(
                self.max_density_kg_m3, top)

    def table(self) -> dict:
        return {name: dict(entry) for name, (_, entry) in self._best.items()}


_UNDEFINED = {"value_m_s": math.nan, "time_s": math.nan, "y_m": math.nan, "z_m": math.nan}
