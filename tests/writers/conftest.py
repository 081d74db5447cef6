"""A synthetic but realistic run record: a triangular heap collapsing along the channel.

The column (H0 x L0) spreads into a heap h(y, t) = H(t) (1 - (y / L(t))^p(t)) whose
exponent p falls from ~30 (a block) to 1 (a triangle) while the front L(t) travels out,
with H(t) chosen so that the cross-section area H0 L0 is conserved. Fields, run-out and
particles are derived from it so the plots look like a real run.
"""

from __future__ import annotations

import numpy as np
import pytest

from runout.record import FieldSeries, ProfileSeries, RunRecord, TrajectorySeries

H0_M, L0_M, LF_M = 0.165, 0.15, 0.40
BULK_DENSITY_KG_M3 = 1200.0


def heap_height_m(y_m: np.ndarray, t_s: float) -> np.ndarray:
    """Area-conserving heap profile at time t (zero beyond the front)."""
    front_m = L0_M + (LF_M - L0_M) * (1.0 - np.exp(-t_s / 0.25))
    p = 1.0 + 30.0 * np.exp(-t_s / 0.15)
    top_m = H0_M * L0_M * (p + 1.0) / (p * front_m)
    return np.where(y_m < front_m, top_m * (1.0 - (y_m / front_m) ** p), 0.0)


def synthetic_record(*, profiles=True, fields=True, trajectories=True) -> RunRecord:
    times_s = np.round(np.arange(0.0, 2.5 + 1e-9, 0.05), 10)
    y_bins_m = np.arange(0.005, 1.0, 0.01)
    heights = np.array([heap_height_m(y_bins_m, t) for t in times_s])
    # run-out: 95% of the cross-section area from the back wall
    cumulative = np.cumsum(heights, axis=1)
    runout_m = y_bins_m[np.argmax(cumulative >= 0.95 * cumulative[:, -1:], axis=1)]
    front_m = np.array([y_bins_m[h > 0].max() for h in heights])
    furthest_m = front_m + 0.02 * np.sqrt(times_s)
    kinetic_j = 3.0 * times_s * np.exp(-times_s / 0.2)
    record = RunRecord(
        request={
            "scene": {"channel": {"length_m": 2.15, "width_m": 0.15, "height_m": 0.35,
                                  "reservoir_length_m": 0.15},
                      "material": {"density_kg_m3": 2000.0}},
            "run": {"end_time_s": 2.5, "output_interval_s": 0.05, "seed": 1},
            "outputs": ["runout", "profiles", "fields", "peaks", "particles"],
            "note": "unicode µ and NaN-free",
        },
        summary={
            "column": {"particle_count": 500, "height_m": H0_M, "aspect_ratio": 1.1},
            "runout": {"final_m": float(runout_m[-1]), "mass_fraction": 0.95,
                       "time_s": times_s.tolist(), "length_m": runout_m.tolist()},
        },
        times_s=times_s,
        runout_m=runout_m,
        front_m=front_m,
        furthest_m=furthest_m,
        energies={
            "kinetic_j": kinetic_j,
            "potential_j": 20.0 - 5.0 * (1.0 - np.exp(-times_s / 0.3)),
            "elastic_j": 1e-3 * np.exp(-times_s),
        },
    )
    if profiles:
        record.profiles = ProfileSeries(y_m=y_bins_m, height_m=heights)
    if fields:
        record.fields = _fields(times_s)
        record.summary["peaks"] = _peaks(record.fields)
    if trajectories:
        record.trajectories = _trajectories()
    return record.validate()


def _fields(times_s: np.ndarray) -> FieldSeries:
    y_m = np.arange(0.005, 1.0, 0.01)
    z_m = np.arange(0.005, 0.3, 0.01)
    yy, zz = np.meshgrid(y_m, z_m)  # (Nz, Ny)
    density, vy, vz = [], [], []
    for t in times_s:
        h = heap_height_m(y_m, t)[None, :]
        front = max(y_m[h[0] > 0].max(), 1e-3)
        smooth_surface = 0.5 * (1.0 + np.tanh((h - zz) / 0.008))
        density.append(BULK_DENSITY_KG_M3 * smooth_surface * (h > 0.0))
        surge = t / 0.3 * np.exp(1.0 - t / 0.3)
        slump = t / 0.2 * np.exp(1.0 - t / 0.2)
        depth = np.clip(zz / np.maximum(h, 1e-3), 0.0, 1.0)
        vy.append(1.4 * surge * (yy / front) * depth)
        vz.append(-0.9 * slump * np.clip(1.0 - yy / front, 0.0, 1.0) * depth
                  + 0.05 * surge * np.sin(np.pi * yy / front) * depth)
    return FieldSeries(y_m=y_m, z_m=z_m, times_s=times_s.copy(),
                       density_kg_m3=np.array(density), vy_m_s=np.array(vy),
                       vz_m_s=np.array(vz))


def _peaks(fields: FieldSeries) -> dict:
    """Peak table of the synthetic field, by brute force over the occupied cells."""
    occupied = fields.density_kg_m3 >= 0.05 * BULK_DENSITY_KG_M3
    table = {}
    for key, series, sign in (("vy", fields.vy_m_s, 1.0), ("vz", fields.vz_m_s, -1.0)):
        flat = np.argmax(np.where(occupied, sign * series, -np.inf))
        t, iz, iy = np.unravel_index(flat, series.shape)
        table[key] = {"value_m_s": float(series[t, iz, iy]), "time_s": float(fields.times_s[t]),
                      "y_m": float(fields.y_m[iy]), "z_m": float(fields.z_m[iz])}
    return table


def _trajectories(n_frames: int = 3, n_particles: int = 40) -> TrajectorySeries:
    rng = np.random.default_rng(7)
    position = rng.uniform([0.0, 0.0, 0.0], [0.15, 0.15, 0.16], size=(n_frames, n_particles, 3))
    return TrajectorySeries(
        step=np.array([0, 350, 700], dtype=np.int64)[:n_frames],
        time_s=np.array([0.0, 0.5, 1.0])[:n_frames],
        position_m=position,
        velocity_m_s=rng.normal(0.0, 0.3, size=(n_frames, n_particles, 3)),
        angular_velocity_rad_s=rng.normal(0.0, 10.0, size=(n_frames, n_particles, 3)),
        radius_m=rng.uniform(5e-3, 1.5e-2, size=n_particles),
        mass_kg=rng.uniform(1e-3, 3e-2, size=n_particles),
    )


@pytest.fixture
def make_record():
    """Factory: `make_record(profiles=..., fields=..., trajectories=...)`."""
    return synthetic_record
