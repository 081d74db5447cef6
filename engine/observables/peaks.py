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


def bulk_density_threshold_kg_m3(
    particle_density_kg_m3: float, solid_fraction: float = 0.6, fraction_of_bulk: float = 0.1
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
    y = np.asarray(y_m, dtype=np.float64)
    z = np.asarray(z_m, dtype=np.float64)
    shape = (times.size, z.size, y.size)
    named = (("vy_series", vy_series), ("vz_series", vz_series), ("density_series", density_series))
    for name, series in named:
        if np.shape(series) != shape:
            raise ValueError(f"{name} must be shaped (T, Nz, Ny) = {shape}, got {np.shape(series)}")
    dense = np.asarray(density_series) > min_density_kg_m3
    return {
        "vy": _extreme(np.asarray(vy_series, dtype=np.float64), dense, times, y, z, sign=1.0),
        "vz": _extreme(np.asarray(vz_series, dtype=np.float64), dense, times, y, z, sign=-1.0),
    }


def _extreme(series, dense, times, y, z, sign) -> dict:
    """Where sign * series is largest among dense, finite nodes."""
    candidate = np.where(dense & np.isfinite(series), sign * series, -np.inf)
    flat = int(np.argmax(candidate))
    if candidate.flat[flat] == -np.inf:
        return {"value_m_s": math.nan, "time_s": math.nan, "y_m": math.nan, "z_m": math.nan}
    t, k, j = np.unravel_index(flat, series.shape)
    return {"value_m_s": float(series[t, k, j]), "time_s": float(times[t]),
            "y_m": float(y[j]), "z_m": float(z[k])}
