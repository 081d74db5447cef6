"""Log-normal and Rosin-Rammler PSDs: the engine samples the table the contract builds of
the law (runout.plan.engine_psd); the draws against the analytic truncated CDF
(Kolmogorov-Smirnov at a tolerance from the sample size), the truncation, the table's error,
and the moments the admission uses (api_schemas) against the engine's and the closed forms."""

import math
from statistics import NormalDist

import numpy as np
import pytest

from api_schemas import psd_moments
from api_schemas.limits import ANALYTIC_PSD_SEGMENTS
from pydantic import ValidationError

from api_schemas.scene import LognormalPsd, RosinRammlerPsd
from engine import psd as P
from runout.plan import engine_psd

PHI = NormalDist().cdf
N = 20_000
# Kolmogorov's distribution: P(sqrt(N) D > 1.95) = 0.001. The draws are seeded, so a pass is
# a pass every time; a wrong sampler is off by far more (a basis mix-up by ~0.3).
KS_CRITICAL = 1.95 / math.sqrt(N)


def ks_statistic(samples: np.ndarray, cdf) -> float:
    x = np.sort(samples)
    f = cdf(x)
    i = np.arange(1, x.size + 1)
    return float(max(np.max(i / x.size - f), np.max(f - (i - 1) / x.size)))


def truncated_lognormal_cdf(d, median_m, sigma_g, low_m, high_m):
    """Closed form: ln d normal (median, ln sigma_g), truncated to [low, high] and renormalised."""
    s = math.log(sigma_g)
    z = np.vectorize(lambda x: PHI((math.log(x) - math.log(median_m)) / s))
    lo, hi = PHI((math.log(low_m) - math.log(median_m)) / s), PHI((math.log(high_m) - math.log(median_m)) / s)
    return np.clip((z(np.clip(d, low_m, high_m)) - lo) / (hi - lo), 0.0, 1.0)


def number_cdf_by_quadrature(psd, d):
    """Number CDF of a PSD given by mass, from its analytic mass CDF: density / d^3, integrated
    (trapezoid on 4e5 points in log d) — independent of the 1024-segment table."""
    x = np.geomspace(psd.min_diameter_m, psd.max_diameter_m, 400_001)
    w = np.gradient(psd.truncated_cdf(x), x) * x**-3.0
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(x))))
    return np.interp(d, x, cum / cum[-1])


class Analytic:
    """A request's analytic PSD (the schema model), the engine's table of it, and its truncated
    analytic cumulative fraction (psd_moments' closed forms) for the checks below."""

    def __init__(self, model):
        self.model, self.basis = model, model.basis
        self.table = engine_psd(model)
        self.min_diameter_m = 2.0 * float(self.table.radius_m[0])
        self.max_diameter_m = 2.0 * float(self.table.radius_m[-1])

    def cdf(self, d_m: float) -> float:
        m = self.model
        if m.kind == "lognormal":
            return psd_moments.lognormal_cdf(d_m, m.d50_m, m.sigma_g)
        return psd_moments.rosin_rammler_cdf(d_m, m.d63_m, m.spread_n)

    def truncated_cdf(self, d_m) -> np.ndarray:
        d = np.clip(np.asarray(d_m, dtype=np.float64), self.min_diameter_m, self.max_diameter_m)
        f = np.vectorize(self.cdf, otypes=[np.float64])(d)
        lo, hi = self.cdf(self.min_diameter_m), self.cdf(self.max_diameter_m)
        return np.clip((f - lo) / (hi - lo), 0.0, 1.0)

    def __repr__(self) -> str:
        return repr(self.model)


def lognormal(**kwargs) -> Analytic:
    return Analytic(LognormalPsd(kind="lognormal", **kwargs))


def rosin_rammler(**kwargs) -> Analytic:
    return Analytic(RosinRammlerPsd(kind="rosin_rammler", **kwargs))


LOGNORMALS = [(1e-3, 1.2, "number"), (1e-3, 2.0, "number"), (2e-3, 2.0, "mass"), (1e-2, 5.0, "mass")]
ROSIN_RAMMLERS = [(3e-3, 1.0, "number"), (2e-3, 2.0, "number"), (2e-3, 2.0, "mass"), (5e-3, 4.0, "mass")]


@pytest.mark.parametrize("d50, sigma_g, basis", LOGNORMALS)
def test_lognormal_draws_follow_the_truncated_cdf(d50, sigma_g, basis):
    psd = lognormal(d50_m=d50, sigma_g=sigma_g, basis=basis)
    low, high = psd.min_diameter_m, psd.max_diameter_m
    z99 = NormalDist().inv_cdf(0.99)
    assert low == pytest.approx(d50 * sigma_g**-z99, rel=1e-12) and high == pytest.approx(d50 * sigma_g**z99, rel=1e-12)
    d = 2.0 * P.sample_radii(psd.table, N, np.random.default_rng(7))
    assert d.min() >= low and d.max() <= high  # the truncation is respected
    # by number the median is d50 (basis "number") or d50 sigma_g^(-3 ln sigma_g) (Hatch-Choate, by mass)
    number_median = d50 if basis == "number" else d50 * math.exp(-3.0 * math.log(sigma_g) ** 2)
    assert ks_statistic(d, lambda x: truncated_lognormal_cdf(x, number_median, sigma_g, low, high)) < KS_CRITICAL
    # the mass-weighted draws follow the mass distribution: median d50 (by mass) or d50 sigma_g^(3 ln sigma_g)
    mass_median = d50 if basis == "mass" else d50 * math.exp(3.0 * math.log(sigma_g) ** 2)
    grid = np.geomspace(low, high, 200)
    mass_cdf = np.array([np.sum(d[d <= x] ** 3) for x in grid]) / np.sum(d**3)
    n_eff = np.sum(d**3) ** 2 / np.sum(d**6)  # effective size of a weighted sample
    if n_eff < 1000:  # sigma_g = 5 by mass: a few dozen grains hold the mass, the bound does not apply
        return
    assert np.max(np.abs(mass_cdf - truncated_lognormal_cdf(grid, mass_median, sigma_g, low, high))) < 1.95 / math.sqrt(n_eff)


@pytest.mark.parametrize("d63, n, basis", ROSIN_RAMMLERS)
def test_rosin_rammler_draws_follow_the_truncated_cdf(d63, n, basis):
    psd = rosin_rammler(d63_m=d63, spread_n=n, basis=basis, lower_fraction=0.02, upper_fraction=0.98)
    low, high = psd.min_diameter_m, psd.max_diameter_m
    assert low == pytest.approx(d63 * (-math.log(0.98)) ** (1 / n), rel=1e-12)
    assert high == pytest.approx(d63 * math.log(50.0) ** (1 / n), rel=1e-12)
    d = 2.0 * P.sample_radii(psd.table, N, np.random.default_rng(11))
    assert d.min() >= low and d.max() <= high
    if basis == "number":
        f_lo, f_hi = 0.02, 0.98

        def cdf(x):
            return np.clip((-np.expm1(-((np.clip(x, low, high) / d63) ** n)) - f_lo) / (f_hi - f_lo), 0, 1)
    else:
        def cdf(x):
            return number_cdf_by_quadrature(psd, x)
    assert ks_statistic(d, cdf) < KS_CRITICAL


@pytest.mark.parametrize("psd", [
    *[lognormal(d50_m=d, sigma_g=s, basis=b) for d, s, b in LOGNORMALS],
    *[rosin_rammler(d63_m=d, spread_n=n, basis=b) for d, n, b in ROSIN_RAMMLERS],
    lognormal(d50_m=1e-3, sigma_g=1.01, basis="mass", lower_fraction=0.45, upper_fraction=0.55),
    rosin_rammler(d63_m=0.1, spread_n=0.5, basis="number", lower_fraction=0.05, upper_fraction=0.9),  # the widest
], ids=repr)
def test_the_table_is_within_its_stated_error_of_the_analytic_cdf(psd):
    d = np.geomspace(psd.min_diameter_m, psd.max_diameter_m, 5001)
    table = P.cumulative_fraction(psd.table, 0.5 * d, psd.basis)
    assert np.max(np.abs(table - psd.truncated_cdf(d))) < 4e-6  # in its own basis
    assert psd.table.radius_m.size == ANALYTIC_PSD_SEGMENTS + 1
    assert np.all(np.diff(psd.table.radius_m) > 0.0)


@pytest.mark.parametrize("d50, sigma_g, basis", LOGNORMALS)
def test_the_other_basis_is_within_3e_5_for_a_lognormal(d50, sigma_g, basis):
    psd = lognormal(d50_m=d50, sigma_g=sigma_g, basis=basis)
    low, high = psd.min_diameter_m, psd.max_diameter_m
    other = "mass" if basis == "number" else "number"
    median = d50 * math.exp((3.0 if other == "mass" else -3.0) * math.log(sigma_g) ** 2)
    d = np.geomspace(low, high, 3001)
    exact = truncated_lognormal_cdf(d, median, sigma_g, low, high)
    assert np.max(np.abs(P.cumulative_fraction(psd.table, 0.5 * d, other) - exact)) < 3e-5


@pytest.mark.parametrize("psd", [
    *[lognormal(d50_m=d, sigma_g=s, basis=b, lower_fraction=0.005) for d, s, b in LOGNORMALS],
    *[rosin_rammler(d63_m=d, spread_n=n, basis=b, upper_fraction=0.999) for d, n, b in ROSIN_RAMMLERS[1:]],
    rosin_rammler(d63_m=5e-3, spread_n=1.0, basis="number", upper_fraction=0.999),
], ids=repr)
def test_the_admission_measures_the_table_the_engine_samples(psd):
    """The engine samples the contract's table, and the contract's moments of it (the
    column-height estimate, the count from mass) are the engine's statistics of it."""
    schema = psd.model
    radius_m, fraction = schema.table
    assert np.array_equal(radius_m, psd.table.radius_m) and np.array_equal(fraction, psd.table.cumulative_fraction)
    stats = P.psd_statistics(psd.table)
    assert schema.max_radius_m == stats.max_radius_m and schema.min_radius_m == stats.min_radius_m
    assert psd_moments.sphere_volume_m3(schema.number_moment(3)) == pytest.approx(stats.mean_volume_m3, rel=1e-12)
    assert schema.number_moment(1) == pytest.approx(stats.number_mean_radius_m, rel=1e-12)
    # the expected count of a total mass is the engine's count
    assert P.count_for_total_mass(psd.table, 10.0, 2500.0) == round(10.0 / (2500.0 * psd_moments.sphere_volume_m3(
        schema.number_moment(3))))


@pytest.mark.parametrize("d50, sigma_g, basis", LOGNORMALS)
def test_mean_volume_against_the_closed_form_and_the_draws(d50, sigma_g, basis):
    """E[d^3] of a truncated log-normal by number: exp(3 mu + 9 s^2 / 2) (Phi(b - 3s) - Phi(a - 3s))
    / (Phi(b) - Phi(a)), a, b the standardised truncation points."""
    psd = lognormal(d50_m=d50, sigma_g=sigma_g, basis=basis)
    s = math.log(sigma_g)
    mu = math.log(d50) - (3.0 * s * s if basis == "mass" else 0.0)  # of the number distribution
    a, b = ((math.log(x) - mu) / s for x in (psd.min_diameter_m, psd.max_diameter_m))
    mean_d3 = math.exp(3 * mu + 4.5 * s * s) * (PHI(b - 3 * s) - PHI(a - 3 * s)) / (PHI(b) - PHI(a))
    stats = P.psd_statistics(psd.table)
    assert stats.mean_volume_m3 == pytest.approx(math.pi / 6.0 * mean_d3, rel=2e-4)
    volumes = 4.0 / 3.0 * math.pi * P.sample_radii(psd.table, N, np.random.default_rng(3)) ** 3
    assert abs(volumes.mean() - stats.mean_volume_m3) < 4.0 * volumes.std() / math.sqrt(N)
    # the mass median (d50 by mass) is where the engine's statistics put it
    if basis == "mass":
        assert stats.d50_m == pytest.approx(d50, rel=1e-5)
    else:
        assert stats.number_d50_m == pytest.approx(d50, rel=1e-5)


def test_sampling_is_seeded_and_one_uniform_a_particle():
    psd = rosin_rammler(d63_m=2e-3, spread_n=2.0, basis="mass")
    a = P.sample_radii(psd.table, 1000, np.random.default_rng(5))
    rng = np.random.default_rng(5)
    b = P.sample_radii(psd.table, 1000, rng)
    assert np.array_equal(a, b) and rng.random() == np.random.default_rng(5).random(1001)[-1]


@pytest.mark.parametrize("kwargs", [
    {"d50_m": 0.0, "sigma_g": 2.0, "basis": "number"},
    {"d50_m": 1e-3, "sigma_g": 1.0, "basis": "number"},
    {"d50_m": 1e-3, "sigma_g": 2.0, "basis": "volume"},
    {"d50_m": 1e-3, "sigma_g": 2.0, "basis": "number", "lower_fraction": 0.6, "upper_fraction": 0.5},
])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValidationError):
        lognormal(**kwargs)
