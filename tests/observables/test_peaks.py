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


def _brute_force(times, y, z, vy, vz, rho, threshold):
    """argmax over the whole stacked (T, Nz, Ny) series: the definition the tracker must meet."""
    out = {}
    for name, series, sign in (("vy", vy, 1.0), ("vz", vz, -1.0)):
        candidate = np.where((rho > threshold) & np.isfinite(series), sign * series, -np.inf)
        flat = int(np.argmax(candidate))
        t, k, j = np.unravel_index(flat, series.shape)
        out[name] = {"value_m_s": float(series[t, k, j]), "time_s": float(times[t]),
                     "y_m": float(y[j]), "z_m": float(z[k])}
    return out


@pytest.mark.parametrize("seed", range(5))
def test_frame_by_frame_tracker_equals_the_whole_series_argmax(seed):
    from engine.observables.peaks import PeakTracker

    rng = np.random.default_rng(seed)
    t, nz, ny = 7, 5, 6
    times, y, z = np.linspace(0, 0.6, t), np.linspace(0, 0.5, ny), np.linspace(0, 0.4, nz)
    vy = np.round(rng.normal(size=(t, nz, ny)), 1)  # rounding makes ties across frames
    vz = np.round(rng.normal(size=(t, nz, ny)), 1)
    vy[rng.random(vy.shape) < 0.1] = np.nan
    rho = rng.uniform(0, 1000, size=(t, nz, ny))
    tracker = PeakTracker(y, z, 300.0)
    for i in range(t):
        tracker.add(times[i], rho[i], vy[i], vz[i])
    assert tracker.table() == _brute_force(times, y, z, vy, vz, rho, 300.0)
    assert tracker.max_density_kg_m3 == rho.max()
