"""Exact number moments E[r^k] of a piecewise-linear cumulative radius distribution.

Needed at validation time (column volume, count from mass, mean diameter) without
importing the engine, so it is self-contained. On segment i (radii a_i..b_i, fraction step
dF_i) the table's density is constant, s_i = dF_i / (b_i - a_i):

- basis "number": the number density is s_i, so E[r^k] = sum_i s_i I(a_i, b_i, k);
- basis "mass": a mass fraction dF holds dF / r^3 particles (up to a constant), so the
  number density is proportional to s_i r^-3 and
  E[r^k] = sum_i s_i I(a_i, b_i, k - 3) / sum_i s_i I(a_i, b_i, -3),

with I(a, b, p) = integral of r^p from a to b.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

Basis = Literal["number", "mass"]


def power_integral(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """Integral of r**p dr from a to b, elementwise."""
    if p == -1:
        return np.log(b / a)
    return (b ** (p + 1) - a ** (p + 1)) / (p + 1)


def table_number_moment(radius_m: np.ndarray, cumulative_fraction: np.ndarray,
                        basis: Basis, k: int) -> float:
    """E[r^k] over the NUMBER distribution of a valid table (m^k)."""
    r = np.asarray(radius_m, dtype=np.float64)
    f = np.asarray(cumulative_fraction, dtype=np.float64)
    a, b = r[:-1], r[1:]
    density = np.diff(f) / (b - a)
    if basis == "number":
        return float(np.sum(density * power_integral(a, b, k)))
    return float(np.sum(density * power_integral(a, b, k - 3))
                 / np.sum(density * power_integral(a, b, -3)))


def sphere_volume_m3(radius_cubed_m3: float) -> float:
    """4/3 pi r^3, from r^3 (so that a mean of r^3 gives the mean volume)."""
    return 4.0 / 3.0 * math.pi * radius_cubed_m3
