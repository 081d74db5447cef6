"""Peak table on synthetic field series."""

import math

import numpy as np
import pytest

from engine.observables.peaks import bulk_density_threshold_kg_m3, peak_table

T, NZ, NY = 3, 4, 5
TIMES = np.array([0.1, 0.2, 0.3])
Y = np.linspace(0.0, 0.4, NY)
Z = np.linspace(0.0, 0.3, NZ)


def series():
    vy = np.zeros((T, NZ, NY))
    vz = np.zeros((T, NZ, NY))
    rho = np.full((T, NZ, NY), 1000.0)
    vy[1, 2, 3] = 2.5  # the dense peak
    vy[2, 3, 4], rho[2, 3, 4] = 9.0, 50.0  # faster but nearly empty: ignored
    vz[2, 1, 0] = -1.5
    vz[0, 0, 1] = -1.2
    vz[1, 3, 2], rho[1, 3, 2] = -7.0, 10.0  # ignored
    vy[0, 0, 0] = np.nan  # NaN nodes are skipped
    return vy, vz, rho


def test_peaks_only_where_dense():
    vy, vz, rho = series()
    table = peak_table(TIMES, Y, Z, vy, vz, rho, min_density_kg_m3=120.0)
    assert table["vy"] == {"value_m_s": 2.5, "time_s": 0.2, "y_m": Y[3], "z_m": Z[2]}
    assert table["vz"] == {"value_m_s": -1.5, "time_s": 0.3, "y_m": Y[0], "z_m": Z[1]}


def test_without_threshold_the_sparse_nodes_win():
    vy, vz, rho = series()
    table = peak_table(TIMES, Y, Z, vy, vz, rho, min_density_kg_m3=0.0)
    assert table["vy"]["value_m_s"] == 9.0 and table["vz"]["value_m_s"] == -7.0


def test_nothing_dense_gives_nan():
    vy, vz, rho = series()
    table = peak_table(TIMES, Y, Z, vy, vz, rho, min_density_kg_m3=1e4)
    assert all(math.isnan(v) for part in table.values() for v in part.values())


def test_shape_mismatch_is_rejected():
    vy, vz, rho = series()
    with pytest.raises(ValueError):
        peak_table(TIMES, Y, Z, vy[:, :, :-1], vz, rho, 120.0)


def test_bulk_density_threshold():
    assert bulk_density_threshold_kg_m3(2000.0) == pytest.approx(120.0)
