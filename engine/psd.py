"""Particle size distributions: exact inverse-transform sampling, grading statistics, count from mass.

A distribution is either `Monodisperse` or a `TablePSD`: a piecewise-linear cumulative
distribution of radius, by number or by mass. An analytic law of the request (log-normal,
Rosin-Rammler) reaches the engine as the table the contract samples it as
(api_schemas.psd_moments.analytic_table, via runout.plan.engine_psd), so the admission and
the engine measure one distribution and its formulas live in one place. Everything here is exact (closed-form
per segment), so the statistics of a table are analytic and sampling has no grid error.

Per segment k (radii r_k..r_{k+1}, fraction step dF_k) the density of the table's basis is
constant, q_k = dF_k / (r_{k+1} - r_k). The NUMBER density is therefore proportional to
    q_k * r**p,   p = 0 for basis "number",  p = -3 for basis "mass"
(a mass fraction dF holds dF / (rho 4/3 pi r^3) particles). Every moment and every
partial integral is then a sum of integrals of r**q over segments, with q integer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Basis = Literal["number", "mass"]


@dataclass(frozen=True)
class Monodisperse:
    """All particles have the same radius."""

    radius_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m must be finite and > 0, got {self.radius_m}")


@dataclass(frozen=True, eq=False)
class TablePSD:
    """Piecewise-linear cumulative distribution of radius, by number or by mass.

    `cumulative_fraction[i]` is the fraction (of the count, or of the mass) of particles
    with radius <= `radius_m[i]`; it rises to exactly 1. A sieve table may start above 0
    (the finest sieve passes some of the material, `below_finest_fraction` = F[0] < 1): those
    finer grains are left out and the rest is rescaled to 0..1, F' = (F - F[0]) / (1 - F[0]),
    i.e. the grading of what the finest sieve retains. A table starting at exactly 0 is kept
    as given (the same bits as before).
    """

    radius_m: np.ndarray
    cumulative_fraction: np.ndarray
    basis: Basis = "number"
    below_finest_fraction: float = field(default=0.0, init=False)  # the given F[0], left out

    def __post_init__(self) -> None:
        r = np.array(self.radius_m, dtype=np.float64)
        f = np.array(self.cumulative_fraction, dtype=np.float64)
        if r.ndim != 1 or r.shape != f.shape or r.size < 2:
            raise ValueError("radius_m and cumulative_fraction must be 1-D of equal length >= 2")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(f))):
            raise ValueError("radius_m and cumulative_fraction must be finite")
        if r[0] <= 0.0 or np.any(np.diff(r) <= 0.0):
            raise ValueError("radius_m must be > 0 and strictly increasing")
        if not 0.0 <= f[0] < 1.0 or f[-1] != 1.0 or np.any(np.diff(f) < 0.0):
            raise ValueError("cumulative_fraction must be non-decreasing from [0, 1) to 1")
        below = float(f[0])
        if below > 0.0:  # the part below the finest sieve is left out (see the class docstring)
            f = (f - below) / (1.0 - below)
            f[0], f[-1] = 0.0, 1.0
        object.__setattr__(self, "below_finest_fraction", below)
        if self.basis not in ("number", "mass"):
            raise ValueError(f"basis must be 'number' or 'mass', got {self.basis!r}")
        r.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "radius_m", r)
        object.__setattr__(self, "cumulative_fraction", f)


PSD = Monodisperse | TablePSD


@dataclass(frozen=True)
class PSDStats:
    """Grading statistics. Diameters d*_m are mass-based (soil / bulk-solids convention:
    d60 is the sieve size passing 60% of the mass); number_d*_m are by count."""

    d10_m: float
    d50_m: float
    d60_m: float
    uniformity_coefficient: float  # mass-based d60 / d10
    number_d10_m: float
    number_d50_m: float
    number_d60_m: float
    number_mean_radius_m: float  # E[r] over the number distribution
    mass_mean_radius_m: float  # sum(m r) / sum(m) = E[r^4] / E[r^3]
    mean_volume_m3: float  # E[4/3 pi r^3] over the number distribution
    min_radius_m: float
    max_radius_m: float


# --- exact per-segment algebra -------------------------------------------------------


def _power_integral(a: np.ndarray, b: np.ndarray, q: int) -> np.ndarray:
    """Integral of r**q from a to b (elementwise)."""
    if q == -1:
        return np.log(b / a)
    return (b ** (q + 1) - a ** (q + 1)) / (q + 1)


def _power_integral_inverse(a: np.ndarray, t: np.ndarray, q: int) -> np.ndarray:
    """The b with integral of r**q from a to b equal to t (q != -1 is all we need)."""
    return (a ** (q + 1) + (q + 1) * t) ** (1.0 / (q + 1))


def _segments(psd: TablePSD) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Segments carrying probability: lower radii, upper radii, basis density q_k, power p.

    Flat segments (no fraction) hold no particles and are dropped, which also keeps the
    inverse transforms free of divisions by zero.
    """
    r, f = psd.radius_m, psd.cumulative_fraction
    df = np.diff(f)
    keep = df > 0.0
    lo, hi = r[:-1][keep], r[1:][keep]
    return lo, hi, df[keep] / (hi - lo), (0 if psd.basis == "number" else -3)


def _number_moment(psd: TablePSD, n: int) -> float:
    """E[r**n] over the number distribution, exactly."""
    lo, hi, q, p = _segments(psd)
    return float(np.sum(q * _power_integral(lo, hi, p + n)) / np.sum(q * _power_integral(lo, hi, p)))


def _quantile(psd: TablePSD, fraction: float, n: int) -> float:
    """Radius below which `fraction` of the r**n-weighted number distribution lies.

    n = 0 gives the number quantile, n = 3 the mass quantile.
    """
    lo, hi, q, p = _segments(psd)
    weight = q * _power_integral(lo, hi, p + n)
    cum = np.concatenate(([0.0], np.cumsum(weight)))
    target = fraction * cum[-1]
    k = int(np.clip(np.searchsorted(cum, target, side="right") - 1, 0, lo.size - 1))
    t = (target - cum[k]) / q[k]
    return float(np.clip(_power_integral_inverse(lo[k], t, p + n), lo[k], hi[k]))


def cumulative_fraction(psd: PSD, radius_m: np.ndarray, basis: Basis = "number") -> np.ndarray:
    """Exact cumulative distribution (number or mass fraction with radius <= radius_m)."""
    if basis not in ("number", "mass"):
        raise ValueError(f"basis must be 'number' or 'mass', got {basis!r}")
    r = np.asarray(radius_m, dtype=np.float64)
    if isinstance(psd, Monodisperse):
        return (r >= psd.radius_m).astype(np.float64)
    lo, hi, q, p = _segments(psd)
    n = 0 if basis == "number" else 3
    weight = q * _power_integral(lo, hi, p + n)
    cum = np.concatenate(([0.0], np.cumsum(weight)))
    rr = np.clip(r[..., None], lo, hi)  # partial integral of every segment up to r
    partial = np.sum(q * _power_integral(lo, rr, p + n), axis=-1)
    return np.clip(partial / cum[-1], 0.0, 1.0)


# --- public API ----------------------------------------------------------------------


def sample_radii(psd: PSD, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` radii drawn from the NUMBER distribution by exact inverse transform.

    One uniform variate per particle (rng.random), so the result is a deterministic
    function of the generator state. A monodisperse PSD draws nothing from rng.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if isinstance(psd, Monodisperse):
        return np.full(count, psd.radius_m, dtype=np.float64)
    lo, hi, q, p = _segments(psd)
    weight = q * _power_integral(lo, hi, p)
    cum = np.concatenate(([0.0], np.cumsum(weight)))
    u = rng.random(count) * cum[-1]
    k = np.clip(np.searchsorted(cum, u, side="right") - 1, 0, lo.size - 1)
    r = _power_integral_inverse(lo[k], (u - cum[k]) / q[k], p)
    return np.clip(r, lo[k], hi[k])


def psd_statistics(psd: PSD) -> PSDStats:
    """Analytic grading statistics of a distribution."""
    if isinstance(psd, Monodisperse):
        d, r = 2.0 * psd.radius_m, psd.radius_m
        return PSDStats(d, d, d, 1.0, d, d, d, r, r, 4.0 / 3.0 * math.pi * r**3, r, r)
    d10, d50, d60 = (2.0 * _quantile(psd, f, 3) for f in (0.1, 0.5, 0.6))
    n10, n50, n60 = (2.0 * _quantile(psd, f, 0) for f in (0.1, 0.5, 0.6))
    lo, hi, _, _ = _segments(psd)
    return PSDStats(
        d10_m=d10, d50_m=d50, d60_m=d60, uniformity_coefficient=d60 / d10,
        number_d10_m=n10, number_d50_m=n50, number_d60_m=n60,
        number_mean_radius_m=_number_moment(psd, 1),
        mass_mean_radius_m=_number_moment(psd, 4) / _number_moment(psd, 3),
        mean_volume_m3=4.0 / 3.0 * math.pi * _number_moment(psd, 3),
        min_radius_m=float(lo[0]), max_radius_m=float(hi[-1]),
    )


def _sample_quantile(sorted_r: np.ndarray, weight: np.ndarray, fraction: float) -> float:
    """Smallest sampled radius whose cumulative weight fraction reaches `fraction`."""
    cum = np.cumsum(weight)
    k = int(np.searchsorted(cum, fraction * cum[-1] * (1.0 - 1e-12), side="left"))
    return float(sorted_r[min(k, sorted_r.size - 1)])


def sample_statistics(radius_m: np.ndarray) -> PSDStats:
    """The statistics of PSDStats for a drawn set of radii (empirical, lower quantiles)."""
    r = np.sort(np.asarray(radius_m, dtype=np.float64).ravel())
    if r.size == 0 or r[0] <= 0.0:
        raise ValueError("need at least one radius, all > 0")
    ones, r3 = np.ones_like(r), r**3
    d10, d50, d60 = (2.0 * _sample_quantile(r, r3, f) for f in (0.1, 0.5, 0.6))
    n10, n50, n60 = (2.0 * _sample_quantile(r, ones, f) for f in (0.1, 0.5, 0.6))
    return PSDStats(
        d10_m=d10, d50_m=d50, d60_m=d60, uniformity_coefficient=d60 / d10,
        number_d10_m=n10, number_d50_m=n50, number_d60_m=n60,
        number_mean_radius_m=float(np.mean(r)),
        mass_mean_radius_m=float(np.sum(r3 * r) / np.sum(r3)),
        mean_volume_m3=float(4.0 / 3.0 * math.pi * np.mean(r3)),
        min_radius_m=float(r[0]), max_radius_m=float(r[-1]),
    )


def count_for_total_mass(psd: PSD, total_mass_kg: float, density_kg_m3: float) -> int:
    """Particle count whose expected mass is `total_mass_kg`: round(M / (rho E[V])).

    This is how the seed keeps the mass of its monodisperse columns: 500 spheres of
    R = 0.01 m at 2000 kg/m^3 weigh 4.189 kg; with radii uniform by number on
    [5e-3, 1.5e-2] m, E[r^3] = (b^4 - a^4) / (4 (b - a)) = 1.25e-6 m^3, so the same mass
    takes 500 / 1.25 = 400 particles. The seed reports 405 (4.245 kg), presumably from a
    random draw's own mean volume rather than the expectation; we use the expectation,
    so the count does not depend on the random seed.
    """
    if not (total_mass_kg > 0.0 and density_kg_m3 > 0.0):
        raise ValueError("total_mass_kg and density_kg_m3 must be > 0")
    count = round(total_mass_kg / (density_kg_m3 * psd_statistics(psd).mean_volume_m3))
    if count < 1:
        raise ValueError(f"total mass {total_mass_kg} kg is less than half a mean particle")
    return int(count)
