"""PSD sampling and statistics against closed-form algebra for the seed's distributions."""

import math

import numpy as np
import pytest

from engine.psd import (
    Monodisperse,
    TablePSD,
    count_for_total_mass,
    cumulative_fraction,
    psd_statistics,
    sample_radii,
    sample_statistics,
)

A, B = 5e-3, 1.5e-2  # the seed's polydisperse radius range
SEED_NUMBER = TablePSD(np.array([A, B]), np.array([0.0, 1.0]), "number")
SEED_MASS = TablePSD(np.array([A, B]), np.array([0.0, 1.0]), "mass")


def number_cdf_of_seed_mass_table(r):
    """Mass uniform on [A, B] => number density ~ r^-3 => F_N = (A^-2 - r^-2) / (A^-2 - B^-2)."""
    r = np.clip(r, A, B)
    return (A**-2 - r**-2) / (A**-2 - B**-2)


def ks_statistic(samples, cdf):
    x = np.sort(samples)
    n = x.size
    f = cdf(x)
    return max(np.max(np.arange(1, n + 1) / n - f), np.max(f - np.arange(n) / n))


# 20000 samples: the 1% critical KS value is 1.63 / sqrt(n) = 0.0115.
KS_LIMIT = 1.63 / math.sqrt(20000)


def test_number_table_sampling_matches_its_piecewise_linear_cdf():
    psd = TablePSD(np.array([1e-3, 2e-3, 4e-3, 5e-3]), np.array([0.0, 0.2, 0.2, 1.0]), "number")
    r = sample_radii(psd, 20000, np.random.default_rng(1))
    assert ks_statistic(r, lambda x: np.interp(x, psd.radius_m, psd.cumulative_fraction)) < KS_LIMIT
    assert not np.any((r > 2e-3) & (r < 4e-3))  # the flat segment holds nothing
    assert r.min() >= 1e-3 and r.max() <= 5e-3


def test_mass_table_sampling_matches_the_analytic_number_cdf():
    r = sample_radii(SEED_MASS, 20000, np.random.default_rng(2))
    assert ks_statistic(r, number_cdf_of_seed_mass_table) < KS_LIMIT
    # and the mass-weighted empirical CDF of the sample is the table's linear one
    order = np.argsort(r)
    mass_cum = np.cumsum(r[order] ** 3) / np.sum(r**3)
    linear = (r[order] - A) / (B - A)
    assert np.max(np.abs(mass_cum - linear)) < 0.02


def test_two_segment_mass_table_against_hand_derived_number_cdf():
    # segments [1,2] mm with mass 0.3 and [2,4] mm with mass 0.7; number weight of a
    # segment = q * (lo^-2 - hi^-2) / 2 with q = dF / dr.
    r0, r1, r2 = 1e-3, 2e-3, 4e-3
    q1, q2 = 0.3 / (r1 - r0), 0.7 / (r2 - r1)

    def cdf(x):
        w1 = q1 * (r0**-2 - np.clip(x, r0, r1) ** -2) / 2
        w2 = q2 * (r1**-2 - np.clip(x, r1, r2) ** -2) / 2
        return (w1 + w2) / (q1 * (r0**-2 - r1**-2) / 2 + q2 * (r1**-2 - r2**-2) / 2)

    psd = TablePSD(np.array([r0, r1, r2]), np.array([0.0, 0.3, 1.0]), "mass")
    r = sample_radii(psd, 20000, np.random.default_rng(3))
    assert ks_statistic(r, cdf) < KS_LIMIT
    x = np.linspace(0.5e-3, 5e-3, 50)
    np.testing.assert_allclose(cumulative_fraction(psd, x, "number"), cdf(x), atol=1e-12)
    np.testing.assert_allclose(
        cumulative_fraction(psd, x, "mass"), np.interp(x, psd.radius_m, psd.cumulative_fraction), atol=1e-12
    )


def test_sampling_is_deterministic_for_a_generator_state():
    a = sample_radii(SEED_MASS, 100, np.random.default_rng(7))
    b = sample_radii(SEED_MASS, 100, np.random.default_rng(7))
    assert np.array_equal(a, b)


def test_monodisperse_gives_exactly_the_radius():
    psd = Monodisperse(0.01)
    r = sample_radii(psd, 500, np.random.default_rng(0))
    assert r.shape == (500,) and np.all(r == 0.01)
    s = psd_statistics(psd)
    assert s.d10_m == s.d60_m == s.number_d50_m == 0.02 and s.uniformity_coefficient == 1.0
    assert s.mean_volume_m3 == pytest.approx(4 / 3 * math.pi * 1e-6, rel=1e-15)


def test_statistics_of_seed_number_uniform_psd_by_hand():
    s = psd_statistics(SEED_NUMBER)
    # number basis: F_N = (r - A) / (B - A)  =>  r_f = A + f (B - A)
    assert s.number_d10_m == pytest.approx(2 * 6e-3, rel=1e-12)
    assert s.number_d50_m == pytest.approx(2 * 1e-2, rel=1e-12)
    assert s.number_d60_m == pytest.approx(2 * 1.1e-2, rel=1e-12)
    # mass basis: F_M = (r^4 - A^4) / (B^4 - A^4)  =>  r_f = (A^4 + f (B^4 - A^4))^(1/4)
    # A^4 = 6.25e-10, B^4 - A^4 = 5e-8: r10^4 = 5.625e-9, r60^4 = 3.0625e-8
    assert s.d10_m == pytest.approx(2 * 5.625e-9**0.25, rel=1e-12)
    assert s.d60_m == pytest.approx(2 * 3.0625e-8**0.25, rel=1e-12)
    assert s.uniformity_coefficient == pytest.approx((3.0625e-8 / 5.625e-9) ** 0.25, rel=1e-12)
    assert s.number_mean_radius_m == pytest.approx(0.01, rel=1e-12)
    # E[r^3] = (B^4 - A^4) / (4 (B - A)) = 1.25e-6; E[r^4] = (B^5 - A^5) / (5 (B - A))
    assert s.mean_volume_m3 == pytest.approx(4 / 3 * math.pi * 1.25e-6, rel=1e-12)
    e4 = (B**5 - A**5) / (5 * (B - A))
    assert s.mass_mean_radius_m == pytest.approx(e4 / 1.25e-6, rel=1e-12)
    assert (s.min_radius_m, s.max_radius_m) == (A, B)


def test_statistics_of_seed_mass_uniform_psd_by_hand():
    s = psd_statistics(SEED_MASS)
    # mass basis: r_f = A + f (B - A)
    assert s.d10_m == pytest.approx(2 * 6e-3, rel=1e-12)
    assert s.d60_m == pytest.approx(2 * 1.1e-2, rel=1e-12)
    assert s.uniformity_coefficient == pytest.approx(11 / 6, rel=1e-12)
    # number: r_f^-2 = A^-2 - f (A^-2 - B^-2)
    for f, got in ((0.1, s.number_d10_m), (0.6, s.number_d60_m)):
        assert got == pytest.approx(2 * (A**-2 - f * (A**-2 - B**-2)) ** -0.5, rel=1e-12)
    # number density ~ r^-3: E[r] = 2AB / (A + B) (harmonic mean), mass-mean = (A + B) / 2
    assert s.number_mean_radius_m == pytest.approx(2 * A * B / (A + B), rel=1e-12)
    assert s.mass_mean_radius_m == pytest.approx((A + B) / 2, rel=1e-12)
    # E[r^3] = (B - A) / ((A^-2 - B^-2) / 2)
    assert s.mean_volume_m3 == pytest.approx(4 / 3 * math.pi * (B - A) / ((A**-2 - B**-2) / 2), rel=1e-12)


def test_sample_statistics_converge_to_the_analytic_ones():
    exact = psd_statistics(SEED_NUMBER)
    drawn = sample_statistics(sample_radii(SEED_NUMBER, 20000, np.random.default_rng(4)))
    names = ("d10_m", "d60_m", "number_d10_m", "number_mean_radius_m", "mass_mean_radius_m", "mean_volume_m3")
    for name in names:
        assert getattr(drawn, name) == pytest.approx(getattr(exact, name), rel=0.02), name


def test_sample_statistics_of_a_hand_set():
    # radii 1,2,3 (masses ~ 1, 8, 27 of 36): mass 10% -> 2 (1/36 < 0.1 <= 9/36), 60% -> 3
    s = sample_statistics(np.array([3.0, 1.0, 2.0]))
    assert (s.d10_m, s.d60_m, s.number_d10_m, s.number_d60_m) == (4.0, 6.0, 2.0, 4.0)
    assert s.number_mean_radius_m == 2.0
    assert s.mass_mean_radius_m == pytest.approx((1 + 16 + 81) / 36)


def test_count_for_total_mass_keeps_the_seed_mass():
    rho = 2000.0
    mono_mass = 500 * rho * 4 / 3 * math.pi * 0.01**3
    assert mono_mass == pytest.approx(4.189, abs=5e-4)
    assert count_for_total_mass(Monodisperse(0.01), mono_mass, rho) == 500
    # E[r^3] = 1.25e-6 m^3 = 1.25 R^3  =>  500 / 1.25 = 400
    assert count_for_total_mass(SEED_NUMBER, mono_mass, rho) == 400
    assert count_for_total_mass(SEED_NUMBER, 2 * mono_mass, rho) == 800


@pytest.mark.parametrize(
    "radius, fraction",
    [
        ([1e-3], [0.0]),
        ([2e-3, 1e-3], [0.0, 1.0]),
        ([0.0, 1e-3], [0.0, 1.0]),
        ([1e-3, 2e-3], [1.0, 1.0]),  # everything passes the finest sieve: nothing left
        ([1e-3, 2e-3], [0.0, 0.9]),
        ([1e-3, 2e-3, 3e-3], [0.0, 0.6, 0.5]),
    ],
)
def test_table_validation_rejects_bad_tables(radius, fraction):
    with pytest.raises(ValueError):
        TablePSD(np.array(radius), np.array(fraction), "number")


def test_a_sieve_table_starting_above_zero_leaves_out_what_passes_the_finest_sieve():
    """F[0] = 0.1: the finer tenth is left out and the rest rescaled, F' = (F - 0.1) / 0.9."""
    psd = TablePSD(np.array([1e-3, 2e-3, 3e-3]), np.array([0.1, 0.55, 1.0]), "mass")
    assert psd.below_finest_fraction == 0.1
    np.testing.assert_allclose(psd.cumulative_fraction, [0.0, 0.5, 1.0], rtol=0, atol=1e-15)
    assert TablePSD(np.array([1e-3, 2e-3]), np.array([0.0, 1.0]), "mass").below_finest_fraction == 0.0


def test_monodisperse_rejects_non_positive_radius():
    with pytest.raises(ValueError):
        Monodisperse(0.0)
