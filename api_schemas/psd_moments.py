"""Exact number moments E[r^k] of a piecewise-linear cumulative radius distribution.

Needed at validation time (column volume, count from mass, mean diameter) without
importing the engine, so it is self-contained. On segment i (radii a_i..b_i, fraction step
dF_i) the table's density is constant, s_i = dF_i / (b_i - a_i):

- basis "number": the number density is s_i, so E[r^k] = sum_i s_i I(a_i, b_i, k);
- basis "mass": a mass fraction dF holds dF / r^3 particles (up to a constant), so the
  number density is proportional to s_i r^-3 and
  E[r^k] = sum_i s_i I(a_i, b_i, k - 3) / sum_i s_i I(a_i, b_i, -3),

with I(a, b, p) = integral of r^p from a to b.

The analytic distributions (log-normal, Rosin-Rammler; issue 26) are turned into such a
table (`analytic_table`: ANALYTIC_PSD_SEGMENTS segments evenly spaced in log d between the
truncation diameters), and the engine samples that table (runout.plan.engine_psd): the
moments the admission uses (column height, count from mass) are exactly those of what the
engine draws from.
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Callable, Literal

import numpy as np

Basis = Literal["number", "mass"]
_NORMAL = NormalDist()


def power_integral(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """Integral of r**p dr from a to b, elementwise."""
    if p == -1:
        return np.log(b / a)
    return (b ** (p + 1) - a ** (p + 1)) / (p + 1)


def retained_fraction(cumulative_fraction) -> np.ndarray:
    """A table's fractions as the engine samples them (engine.psd.TablePSD): a sieve table
    starting above 0 (the finest sieve passes F[0]) has that finer part left out and the rest
    rescaled to 0..1, (F - F[0]) / (1 - F[0]); one starting at exactly 0 is returned as given."""
    f = np.asarray(cumulative_fraction, dtype=np.float64)
    if f[0] == 0.0:
        return f
    g = (f - f[0]) / (1.0 - f[0])
    g[0], g[-1] = 0.0, 1.0
    return g


def table_number_moment(radius_m: np.ndarray, cumulative_fraction: np.ndarray,
                        basis: Basis, k: int) -> float:
    """E[r^k] over the NUMBER distribution of a valid table (m^k), of what the engine
    samples (the part below the finest sieve left out: retained_fraction)."""
    r = np.asarray(radius_m, dtype=np.float64)
    f = retained_fraction(cumulative_fraction)
    a, b = r[:-1], r[1:]
    density = np.diff(f) / (b - a)
    if basis == "number":
        return float(np.sum(density * power_integral(a, b, k)))
    return float(np.sum(density * power_integral(a, b, k - 3))
                 / np.sum(density * power_integral(a, b, -3)))


def lognormal_quantile_m(d50_m: float, sigma_g: float, fraction: float) -> float:
    """d_F = d50 sigma_g^z, z = Phi^-1(F): ln d is normal with mean ln d50, deviation ln sigma_g."""
    return math.exp(math.log(d50_m) + math.log(sigma_g) * _NORMAL.inv_cdf(fraction))


def lognormal_cdf(d_m: float, d50_m: float, sigma_g: float) -> float:
    """F(d) = Phi((ln d - ln d50) / ln sigma_g) = erfc(-(ln d - ln d50) / (sqrt 2 ln sigma_g)) / 2."""
    return 0.5 * math.erfc(-(math.log(d_m) - math.log(d50_m)) / (math.sqrt(2.0) * math.log(sigma_g)))


def rosin_rammler_quantile_m(d63_m: float, spread_n: float, fraction: float) -> float:
    """d_F = d63 (-ln(1 - F))^(1/n), the inverse of F(d) = 1 - exp(-(d/d63)^n)."""
    return d63_m * (-math.log1p(-fraction)) ** (1.0 / spread_n)


def rosin_rammler_cdf(d_m: float, d63_m: float, spread_n: float) -> float:
    """F(d) = 1 - exp(-(d/d63)^n) (Rosin-Rammler, a Weibull distribution of d)."""
    return -math.expm1(-((d_m / d63_m) ** spread_n))


def analytic_table(cdf: Callable[[float], float], low_d_m: float, high_d_m: float,
                   segments: int) -> tuple[np.ndarray, np.ndarray]:
    """(radius_m, cumulative_fraction) of the piecewise-linear table an analytic PSD is sampled
    and measured as: `segments` + 1 diameters evenly spaced in log d from low_d_m to high_d_m
    (the truncation), the cumulative fraction there renormalised to the truncated range,
    exactly 0 and 1 at the ends. The engine is given this table (runout.plan.engine_psd)."""
    i = np.arange(segments + 1, dtype=np.float64)
    lo, hi = math.log(low_d_m), math.log(high_d_m)
    d = np.exp(lo + (hi - lo) * (i / segments))
    d[0], d[-1] = low_d_m, high_d_m
    f = np.array([cdf(float(x)) for x in d])
    f = np.maximum.accumulate((f - f[0]) / (f[-1] - f[0]))
    f[0], f[-1] = 0.0, 1.0
    return 0.5 * d, f


def sphere_volume_m3(radius_cubed_m3: float) -> float:
    """4/3 pi r^3, from r^3 (so that a mean of r^3 gives the mean volume)."""
    return 4.0 / 3.0 * math.pi * radius_cubed_m3
