"""PSD moments (analytic and by quadrature) and the settled-column height estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from api_schemas import get_preset
from api_schemas.limits import PACKING_FRACTION_ESTIMATE
from api_schemas.scene import MonodispersePsd, TablePsd

A_M, B_M = 5e-3, 1.5e-2  # the seed's polydisperse range


def _uniform(basis: str) -> TablePsd:
    return TablePsd(radius_m=[A_M, B_M], cumulative_fraction=[0.0, 1.0], basis=basis)


def test_monodisperse_moments():
    psd = MonodispersePsd(radius_m=0.01)
    assert psd.number_moment(3) == pytest.approx(1e-6, rel=1e-15)
    assert psd.max_radius_m == 0.01


def test_uniform_by_number_moments_by_hand():
    psd = _uniform("number")
    assert psd.number_moment(1) == pytest.approx((A_M + B_M) / 2, rel=1e-12)
    # E[r^3] = (b^4 - a^4) / (4 (b - a)) = (5.0625e-8 - 6.25e-10) / 0.04 = 1.25e-6 m^3
    assert psd.number_moment(3) == pytest.approx(1.25e-6, rel=1e-12)


def test_uniform_by_mass_moments_by_hand():
    # Number density ~ r^-3 on [a, b]: E[r^3] = (b - a) / int r^-3 = 2 (b - a) / (a^-2 - b^-2)
    #                                         = 0.02 / (40000 - 4444.44) = 5.625e-7 m^3
    assert _uniform("mass").number_moment(3) == pytest.approx(5.625e-7, rel=1e-12)


@pytest.mark.parametrize("basis", ["number", "mass"])
@pytest.mark.parametrize("k", [1, 2, 3])
def test_table_moments_match_quadrature(basis, k):
    radii = [2e-3, 4e-3, 4.5e-3, 1e-2, 2e-2]
    fractions = [0.0, 0.3, 0.3, 0.8, 1.0]  # a flat segment included
    psd = TablePsd(radius_m=radii, cumulative_fraction=fractions, basis=basis)
    edges = np.linspace(radii[0], radii[-1], 400_001)
    mid = 0.5 * (edges[1:] + edges[:-1])
    weight = np.diff(np.interp(edges, radii, fractions))  # basis fraction per fine bin
    if basis == "mass":
        weight = weight / mid**3  # particles per unit mass fraction ~ r^-3
    expected = np.sum(weight * mid**k) / np.sum(weight)
    assert psd.number_moment(k) == pytest.approx(expected, rel=1e-6)


def _hand_height_m(count: int, mean_r3_m3: float) -> float:
    volume_m3 = count * 4.0 / 3.0 * math.pi * mean_r3_m3
    return volume_m3 / (0.58 * 0.150 * 0.150)


@pytest.mark.parametrize("name, count, mean_r3_m3, paper_height_m", [
    ("paper-mono-a1.1", 500, 1e-6, 0.165),
    ("paper-poly-a1.1", 405, 1.25e-6, 0.167),
    ("paper-mono-a2.2", 1000, 1e-6, 0.336),
    ("paper-poly-a2.2", 809, 1.25e-6, 0.326),
])
def test_column_height_estimate(name, count, mean_r3_m3, paper_height_m):
    assert PACKING_FRACTION_ESTIMATE == 0.58
    estimate_m = get_preset(name).scene.estimated_column_height_m()
    assert estimate_m == pytest.approx(_hand_height_m(count, mean_r3_m3), rel=1e-12)
    assert estimate_m == pytest.approx(paper_height_m, rel=0.05)  # phi 0.58 vs the seed's packings


def test_mono_a11_height_by_hand():
    # 500 * 4/3 pi (0.01 m)^3 = 2.0944e-3 m^3 over 0.58 * 0.0225 m^2 = 0.16049 m
    assert get_preset("paper-mono-a1.1").scene.estimated_column_height_m() == pytest.approx(0.16049, abs=1e-5)


def test_total_mass_column_volume_is_mass_over_density():
    request = get_preset("paper-mono-a1.1")
    particles = request.scene.particles.model_copy(update={"count": None, "total_mass_kg": 4.0})
    assert particles.solid_volume_m3(2000.0) == pytest.approx(2e-3, rel=1e-15)
