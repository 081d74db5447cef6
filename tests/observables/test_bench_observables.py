"""Heap, discharge and drum observables (engine/observables/{heap,discharge,drum}.py) on
synthetic particle sets whose answers are known by construction: a cone of a given slope,
a uniform disc, a linear discharge with noise, a simple cubic lattice, a tilted bed."""

import math

import numpy as np
import pytest

from engine.observables.discharge import (
    CylinderRegion,
    bulk_density_kg_m3,
    discharged_mass_curve,
    flow_pattern,
    mass_below_plane_kg,
    residual_mass_kg,
    steady_mass_flow,
    time_to_empty_s,
)
from engine.observables.drum import (
    DrumSurface,
    MeanSurfaceProfile,
    airborne_fraction,
    flowing_fraction,
    flowing_layer_thickness_m,
    free_surface_angle,
    near_wall_fraction,
    regime_from_flow,
    shell_speed_ratio,
    surface_curvature_ratio,
    time_average,
)
from engine.observables.heap import (
    angle_of_repose,
    aspect_ratio,
    axisymmetric_profile,
    edge_radius_m,
    final_height_m,
    runout_radius_m,
)
from engine.observables.runout import cluster_mask

GRAIN_R = 1.0e-3
CENTRE = (0.4, -0.3)


def heap(slope_deg, n_target=150_000, seed=0, r_foot=0.1):
    """Grains filling a cone of the given slope(s) on the floor: every grain top below the
    cone's surface h(r, phi) = H - r tan(slope(phi)), H = r_foot tan(slope) of the first."""
    rng = np.random.default_rng(seed)
    slope = slope_deg if callable(slope_deg) else (lambda phi: np.full_like(phi, slope_deg))
    height = r_foot * math.tan(math.radians(slope(np.zeros(1))[0]))
    n = 4 * n_target
    r = r_foot * 1.5 * np.sqrt(rng.random(n))
    phi = rng.uniform(-math.pi, math.pi, n)
    z = rng.uniform(GRAIN_R, height, n)
    keep = z + GRAIN_R <= height - r * np.tan(np.radians(slope(phi)))
    pos = np.column_stack([CENTRE[0] + r * np.cos(phi), CENTRE[1] + r * np.sin(phi), z])[keep]
    return pos, np.full(len(pos), GRAIN_R), height


# ------------------------------------------------------------------------------ heap

@pytest.mark.parametrize("slope", [30.0, 40.0])
def test_angle_of_repose_of_a_cone(slope):
    pos, rad, _ = heap(slope)
    fit = angle_of_repose(pos, rad, CENTRE)
    # tolerance 0.3 deg: the surface points are the highest of ~10^2 random grains a bin,
    # a layer whose depth barely changes along the flank
    assert fit.angle_deg == pytest.approx(slope, abs=0.3)
    assert 0.0 < fit.sigma_deg < 0.2
    assert fit.n_sectors_used == 8 and len(fit.sector_angles_deg) == 8
    assert fit.window_m == pytest.approx((0.2 * fit.height_m, 0.8 * fit.height_m))
    assert "8 azimuthal sectors" in fit.method


def test_angle_of_repose_sigma_is_the_scatter_over_sectors():
    # slope 30 deg where x > 0 (four sectors), 40 deg where x < 0 (the other four)
    pos, rad, _ = heap(lambda phi: np.where(np.cos(phi) > 0.0, 30.0, 40.0), seed=3)
    fit = angle_of_repose(pos, rad, CENTRE, n_sectors=8)
    angles = np.array([40.0] * 2 + [30.0] * 4 + [40.0] * 2)  # sectors from -pi, width pi/4
    assert fit.sector_angles_deg == pytest.approx(angles, abs=0.5)
    assert fit.angle_deg == pytest.approx(35.0, abs=0.3)
    assert fit.sigma_deg == pytest.approx(angles.std(ddof=1) / math.sqrt(8), rel=0.1)


def test_axisymmetric_profile_follows_the_cone():
    slope = 35.0
    pos, rad, height = heap(slope)
    dr = 0.005
    r, h = axisymmetric_profile(pos, rad, CENTRE, dr, r_max_m=0.09)
    assert r == pytest.approx(np.arange(18) * dr + dr / 2)
    # the highest grain of an annulus sits at its inner edge, h = H - (r - dr/2) tan(slope);
    # the apex annulus holds few grains, so its highest lies lower
    expected = height - (r - dr / 2) * math.tan(math.radians(slope))
    assert np.all(np.abs(h - expected)[1:] < 1.0e-3) and abs(h[0] - expected[0]) < 3.0e-3
    # a median is lower than the top, and an empty annulus is NaN
    _, h_med = axisymmetric_profile(pos, rad, CENTRE, dr, r_max_m=0.09, percentile=50.0)
    assert np.all(h_med < h)
    _, h_far = axisymmetric_profile(pos, rad, CENTRE, dr, r_max_m=0.2)
    assert np.isnan(h_far[-1])


def test_runout_radius_of_a_uniform_disc():
    rng = np.random.default_rng(1)
    n, r0 = 200_000, 0.2
    r = r0 * np.sqrt(rng.random(n))
    phi = rng.uniform(0.0, 2 * math.pi, n)
    pos = np.column_stack([CENTRE[0] + r * np.cos(phi), CENTRE[1] + r * np.sin(phi), np.zeros(n)])
    mass = np.full(n, 0.01)
    # the mass within R of a uniform disc is (R / r0)^2 of the total: R_q = r0 sqrt(q);
    # sampling noise of the quantile is ~3e-4 relative at this n
    assert runout_radius_m(pos, mass, CENTRE) == pytest.approx(r0 * math.sqrt(0.95), rel=2e-3)
    assert runout_radius_m(pos, mass, CENTRE, 0.5) == pytest.approx(r0 * math.sqrt(0.5), rel=2e-3)
    assert runout_radius_m(pos, mass, CENTRE, 0.95, radius_m=np.full(n, 0.001)) == pytest.approx(
        r0 * math.sqrt(0.95) + 0.001, rel=2e-3)


def test_runout_radius_weighs_mass_not_count():
    pos = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    assert runout_radius_m(pos, np.array([8.0, 1.0, 1.0]), (0.0, 0.0), 0.8) == 1.0
    assert runout_radius_m(pos, np.array([1.0, 1.0, 8.0]), (0.0, 0.0), 0.8) == 3.0


def _touching_disc(r0, a):
    """A hexagonal monolayer of touching grains of radius a whose centres lie within r0 - a of CENTRE."""
    pts = []
    n = int(r0 / a) + 2
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            x, y = 2 * a * (i + 0.5 * j), 2 * a * j * math.sqrt(3) / 2
            if math.hypot(x, y) <= r0 - a:
                pts.append([CENTRE[0] + x, CENTRE[1] + y, a])
    return np.array(pts)


def test_edge_radius_is_the_disc_and_leaves_out_grains_that_rolled_away():
    a, r0 = 0.005, 0.2
    disc = _touching_disc(r0, a)
    reach = float(np.max(np.hypot(disc[:, 0] - CENTRE[0], disc[:, 1] - CENTRE[1]))) + a
    # single grains and a touching pair that rolled off, three or more diameters clear of the disc
    strays = np.array([[CENTRE[0] + 0.3, CENTRE[1], a], [CENTRE[0], CENTRE[1] - 0.5, a],
                       [CENTRE[0] - 0.35, CENTRE[1], a], [CENTRE[0] - 0.35 - 2 * a, CENTRE[1], a]])
    pos = np.vstack([disc, strays])
    rad = np.full(len(pos), a)
    tol = 0.05 * a
    assert reach == pytest.approx(r0, abs=2 * a)
    assert edge_radius_m(pos, rad, CENTRE, tol) == pytest.approx(reach, rel=1e-12)
    assert runout_radius_m(pos, np.ones(len(pos)), CENTRE, 1.0, radius_m=rad) == pytest.approx(0.5 + a)
    # a chain of touching grains from the rim outwards belongs to the deposit: the edge follows it
    rim = disc[np.argmax(disc[:, 0])]
    chain = np.array([[rim[0] + 2 * a * k, rim[1], a] for k in range(1, 6)])
    pos2 = np.vstack([disc, chain, strays])
    assert edge_radius_m(pos2, np.full(len(pos2), a), CENTRE, tol) == pytest.approx(
        math.hypot(chain[-1, 0] - CENTRE[0], chain[-1, 1] - CENTRE[1]) + a, rel=1e-12)


def test_cluster_mask_matches_brute_force_connectivity():
    rng = np.random.default_rng(3)
    n = 400
    pos = rng.uniform(0.0, 0.2, (n, 3))
    rad = rng.uniform(0.004, 0.008, n)
    tol = 1e-3
    seed = np.zeros(n, dtype=bool)
    seed[[0, 17]] = True
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    touch = d <= rad[:, None] + rad[None, :] + tol
    reached = seed.copy()
    while True:  # the closure of the seeds under touching, by repeated matrix products
        grown = reached | touch[reached].any(axis=0)
        if np.array_equal(grown, reached):
            break
        reached = grown
    got = cluster_mask(pos, rad, tol, seed)
    assert 0 < got.sum() < n
    assert np.array_equal(got, reached)


def test_final_height_and_aspect_ratio():
    pos = np.array([[0.0, 0.0, 0.05], [0.0, 0.01, 0.02], [0.3, 0.0, 0.09]])
    rad = np.array([0.001, 0.002, 0.001])
    assert final_height_m(pos, rad) == pytest.approx(0.091)
    # the grain high on the flank, 0.3 m out, is not the central height
    assert final_height_m(pos, rad, (0.0, 0.0), axis_radius_m=0.05) == pytest.approx(0.051)
    assert aspect_ratio(0.3, 0.15) == pytest.approx(2.0)
    with pytest.raises(ValueError):
        aspect_ratio(0.0, 0.1)


# ------------------------------------------------------------------------------ discharge

def linear_discharge(noise_kg, t_end=12.0, seed=2):
    """M(t) = W (t - t_open) between 0 and M_f, W = 2.5 kg/s, opening at 1 s, M_f = 20 kg."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, t_end, 601)
    m = np.clip(2.5 * (t - 1.0), 0.0, 20.0) + rng.normal(0.0, noise_kg, t.size) * (t > 1.0)
    return t, m


def test_steady_mass_flow_recovers_the_slope():
    sigma_m = 0.02
    t, m = linear_discharge(sigma_m)
    fit = steady_mass_flow(t, m)
    # the window: 20 % and 80 % of the final 20 kg, reached at 1 + 4/2.5 and 1 + 16/2.5 s
    assert fit.window_kg == pytest.approx((4.0, 16.0), abs=0.1)
    assert fit.window_s == pytest.approx((2.6, 7.4), abs=0.05)
    # independent errors on M: the slope's standard error is sigma_M / sqrt(sum (t - t_mean)^2)
    tw = t[(m >= fit.window_kg[0]) & (m <= fit.window_kg[1])]
    assert fit.sigma_kg_s == pytest.approx(sigma_m / math.sqrt(np.sum((tw - tw.mean()) ** 2)), rel=0.15)
    assert abs(fit.mass_flow_kg_s - 2.5) <= 3.0 * fit.sigma_kg_s
    assert "standard error" in fit.method
    # block rates over-state independent errors on M: sqrt(2 n_blocks) sigma_M / T
    blocks = steady_mass_flow(t, m, uncertainty="blocks", n_blocks=8)
    span = fit.window_s[1] - fit.window_s[0]
    assert blocks.sigma_kg_s == pytest.approx(math.sqrt(16) * sigma_m / span, rel=0.4)
    assert blocks.mass_flow_kg_s == fit.mass_flow_kg_s and "blocks" in blocks.method


def test_steady_mass_flow_block_error_of_a_fluctuating_rate():
    # grains leave in bursts: M is a sum of independent increments, W dt + s e per sample,
    # and the mean rate over n samples has the standard error s / (dt sqrt(n))
    rng = np.random.default_rng(8)
    dt, w_true, s_inc = 0.01, 2.5, 0.05
    t = np.arange(4001) * dt
    m = np.concatenate([[0.0], np.cumsum(w_true * dt + s_inc * rng.normal(size=4000))])
    blocks = steady_mass_flow(t, m, uncertainty="blocks", n_blocks=16)
    regression = steady_mass_flow(t, m)
    expected = s_inc / (dt * math.sqrt(blocks.n_points - 1))
    assert blocks.sigma_kg_s == pytest.approx(expected, rel=0.4)
    assert regression.sigma_kg_s < 0.3 * expected  # the regression error ignores the correlation
    assert abs(blocks.mass_flow_kg_s - w_true) <= 3.0 * blocks.sigma_kg_s


def test_steady_mass_flow_ignores_the_start_up():
    t, m = linear_discharge(0.0)
    m = m + np.where(t < 2.0, 1.5 * np.sin(7 * t), 0.0)  # a transient before 8 % of M_f
    fit = steady_mass_flow(t, np.maximum.accumulate(m))
    assert fit.mass_flow_kg_s == pytest.approx(2.5, rel=1e-9)


def test_time_to_empty_and_a_record_that_ends_mid_discharge():
    t, m = linear_discharge(0.0)
    # 99 % of 20 kg at 1 + 19.8 / 2.5 s
    assert time_to_empty_s(t, m) == pytest.approx(1.0 + 19.8 / 2.5, abs=1e-9)
    still_flowing = t <= 7.0
    assert time_to_empty_s(t[still_flowing], m[still_flowing]) is None


def test_discharged_mass_curve_and_residual():
    t = np.array([0.2, 0.0, 0.1, 0.3])
    below = np.array([3.0, 1.0, 2.5, 2.8])  # a grain bounced back above the plane at 0.3 s
    tt, mm = discharged_mass_curve(t, below)
    assert tt == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert mm == pytest.approx([0.0, 1.5, 2.0, 2.0])
    assert discharged_mass_curve(t, below, monotone=False)[1] == pytest.approx([0.0, 1.5, 2.0, 1.8])
    pos = np.array([[0, 0, -0.1], [0, 0, 0.05], [0, 0, 0.2]], dtype=float)
    mass = np.array([1.0, 2.0, 4.0])
    assert mass_below_plane_kg(pos, mass, 0.0) == 1.0
    assert residual_mass_kg(pos, mass, 0.0) == 6.0


def test_bulk_density_of_a_simple_cubic_lattice():
    r, rho_p = 0.5e-3, 2500.0
    a = 2.0 * r  # touching spheres
    ix = np.arange(80)
    g = np.stack(np.meshgrid(ix, ix, ix, indexing="ij"), axis=-1).reshape(-1, 3)
    pos = (g + 0.5) * a
    rad = np.full(len(pos), r)
    mass = np.full(len(pos), rho_p * 4.0 / 3.0 * math.pi * r**3)
    expected = math.pi / 6.0 * rho_p  # solid fraction pi/6
    # region ends on the planes midway between layers, so the layer count is exact; the
    # lattice points in a disc of 30 spacings match its area to ~0.3 % (Gauss circle)
    region = CylinderRegion((40.0 * a, 40.0 * a), 30.0 * a, 10.0 * a, 70.0 * a)
    assert bulk_density_kg_m3(pos, rad, mass, region, wall_margin_m=0.0) == pytest.approx(expected, rel=0.01)
    # the default margin (5 diameters) shrinks the region to R = 25 a, z in [15 a, 65 a]
    assert bulk_density_kg_m3(pos, rad, mass, region) == pytest.approx(expected, rel=0.01)
    assert region.inset(5 * a).volume_m3 == pytest.approx(math.pi * (25 * a) ** 2 * 50 * a)


def test_flow_pattern_mass_and_funnel():
    rng = np.random.default_rng(4)
    n, big_r = 20_000, 0.1
    r = big_r * np.sqrt(rng.random(n))
    phi = rng.uniform(0, 2 * math.pi, n)
    pos = np.column_stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(0.0, 0.3, n)])
    plug = np.tile([0.0, 0.0, -0.2], (n, 1))
    res = flow_pattern(pos, plug, (0.0, 0.0), big_r, 0.1, 0.2, wall_band_m=0.01)
    assert res.pattern == "mass" and res.speed_ratio == pytest.approx(1.0)
    funnel = np.zeros((n, 3))
    funnel[:, 2] = np.where(r < 0.03, -0.2, -0.01)  # a channel over the outlet, a slow rim
    res = flow_pattern(pos, funnel, (0.0, 0.0), big_r, 0.1, 0.2, wall_band_m=0.01)
    assert res.pattern == "funnel" and res.speed_ratio == pytest.approx(0.05)
    assert "heuristic" in res.method
    res = flow_pattern(pos, np.zeros((n, 3)), (0.0, 0.0), big_r, 0.1, 0.2, wall_band_m=0.01)
    assert res.pattern == "none"


# ------------------------------------------------------------------------------ drum

DRUM_C = (0.3, 0.2)  # (x0, z0)
DRUM_R = 0.1


def drum_bed(theta_deg, offset_m, n=80_000, seed=5):
    """Grains filling a drum below the line n = offset at angle theta (all tops below it)."""
    rng = np.random.default_rng(seed)
    th = math.radians(theta_deg)
    inner = DRUM_R - GRAIN_R
    rr = inner * np.sqrt(rng.random(4 * n))
    phi = rng.uniform(0, 2 * math.pi, 4 * n)
    u, w = rr * np.cos(phi), rr * np.sin(phi)
    nn = -u * math.sin(th) + w * math.cos(th)
    keep = nn + GRAIN_R <= offset_m
    u, w = u[keep][:n], w[keep][:n]
    pos = np.column_stack([DRUM_C[0] + u, rng.uniform(0.0, 0.05, u.size), DRUM_C[1] + w])
    return pos, np.full(u.size, GRAIN_R)


@pytest.mark.parametrize("theta, offset", [(35.0, 0.0), (-25.0, 0.0), (50.0, -0.03), (20.0, 0.02)])
def test_free_surface_angle_of_a_tilted_bed(theta, offset):
    pos, rad = drum_bed(theta, offset)
    surf = free_surface_angle(pos, rad, DRUM_C, DRUM_R)
    assert surf.signed_angle_deg == pytest.approx(theta, abs=0.3)
    assert surf.angle_deg == pytest.approx(abs(theta), abs=0.3)
    assert surf.offset_m == pytest.approx(offset, abs=1e-3)
    assert surf.chord_m == pytest.approx(2 * math.sqrt(DRUM_R**2 - offset**2), abs=2e-3)
    half = surf.chord_m / 2
    assert surf.window_s_m == pytest.approx((-half / 2, half / 2))


def test_free_surface_angle_leaves_out_fast_grains():
    pos, rad = drum_bed(30.0, 0.0)
    vel = np.zeros_like(pos)
    flying = np.array([[DRUM_C[0] + 0.01 * k, 0.02, DRUM_C[1] + 0.06] for k in range(-3, 4)])
    vel_flying = np.tile([0.0, 0.0, 2.0], (len(flying), 1))
    all_pos, all_rad = np.vstack([pos, flying]), np.concatenate([rad, np.full(len(flying), GRAIN_R)])
    all_vel = np.vstack([vel, vel_flying])
    polluted = free_surface_angle(all_pos, all_rad, DRUM_C, DRUM_R)
    clean = free_surface_angle(all_pos, all_rad, DRUM_C, DRUM_R, velocity_m_s=all_vel, max_speed_m_s=0.5)
    assert clean.signed_angle_deg == pytest.approx(30.0, abs=0.3)
    assert abs(polluted.signed_angle_deg - 30.0) > abs(clean.signed_angle_deg - 30.0)


def test_time_average_block_error_of_a_correlated_series():
    # AR(1), x_t = phi x_{t-1} + e_t: var(mean) -> var(x) / n (1 + phi) / (1 - phi)
    rng = np.random.default_rng(6)
    n, phi = 2**16, 0.9
    e = rng.normal(0.0, 1.0, n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - phi**2)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    x += 35.0
    expected = math.sqrt(1.0 / (1 - phi**2) / n * (1 + phi) / (1 - phi))
    res = time_average(x)
    assert res.plateau
    assert res.mean == pytest.approx(35.0, abs=5 * expected)
    assert 0.75 * expected < res.sigma < 1.35 * expected
    assert res.naive_sigma < 0.4 * expected  # std / sqrt(n) ignores the correlation
    # independent samples: the blocks change nothing
    iid = time_average(rng.normal(0.0, 1.0, 4096))
    assert iid.sigma == pytest.approx(1 / 64, rel=0.2) and iid.block_size <= 4
    fixed = time_average(x, block_size=1024)
    assert fixed.n_blocks == 64 and fixed.block_size == 1024


def velocity_field(pos, theta_deg, offset, profile):
    """Velocities along the downslope direction with v_down = profile(depth of the centre)."""
    th = math.radians(theta_deg)
    u, w = pos[:, 0] - DRUM_C[0], pos[:, 2] - DRUM_C[1]
    depth = offset - (-u * math.sin(th) + w * math.cos(th))
    e_down = -np.sign(theta_deg) * np.array([math.cos(th), 0.0, math.sin(th)])
    return profile(depth)[:, None] * e_down[None, :]


@pytest.mark.parametrize("theta", [35.0, -30.0])
def test_flowing_layer_thickness(theta):
    pos, rad = drum_bed(theta, 0.0, n=150_000)
    surf = free_surface_angle(pos, rad, DRUM_C, DRUM_R)
    delta = 0.012
    linear = velocity_field(pos, theta, 0.0, lambda d: 0.3 * (1.0 - d / delta))
    layer = flowing_layer_thickness_m(pos, rad, linear, DRUM_C, surf)
    assert layer.thickness_m == pytest.approx(delta, abs=1e-3)
    # a flowing layer over solid-body rotation: v jumps from down the slope to up it
    omega = 1.0
    jump = velocity_field(pos, theta, 0.0, lambda d: np.where(d < delta, 0.3 * (1 - d / delta) + 0.05,
                                                               -omega * d))
    bins = 2 * GRAIN_R
    assert flowing_layer_thickness_m(pos, rad, jump, DRUM_C, surf).thickness_m == pytest.approx(delta, abs=bins)
    at_rest_top = velocity_field(pos, theta, 0.0, lambda d: -omega * (d + 0.01))
    assert flowing_layer_thickness_m(pos, rad, at_rest_top, DRUM_C, surf).thickness_m == 0.0
    all_down = velocity_field(pos, theta, 0.0, lambda d: 0.1 + 0.0 * d)
    assert math.isnan(flowing_layer_thickness_m(pos, rad, all_down, DRUM_C, surf).thickness_m)


def test_surface_curvature_ratio_flat_and_s_shaped():
    pos, rad = drum_bed(30.0, 0.0)
    flat = surface_curvature_ratio(free_surface_angle(pos, rad, DRUM_C, DRUM_R))
    assert flat < 0.005
    pos, rad = drum_bed(30.0, 0.05)  # a fuller drum, then cut to the S-shaped top
    # an S-shaped surface n = A (s / s1)^3, s1 = 0.08 m: over |s| <= s1 (the 10-90 % window
    # of the 0.2 m chord) x^3 minus its best line 0.6 x spans 0.8 A, 0.04 of L for A = 1 cm;
    # the outermost surface points sit up to a bin inside the window (0.8 a^3, a < 1): lower
    th = math.radians(30.0)
    u, w = pos[:, 0] - DRUM_C[0], pos[:, 2] - DRUM_C[1]
    s = u * math.cos(th) + w * math.sin(th)
    n = -u * math.sin(th) + w * math.cos(th)
    keep = n + GRAIN_R <= 0.01 * (s / 0.08) ** 3
    surf = free_surface_angle(pos[keep], rad[keep], DRUM_C, DRUM_R)
    assert surface_curvature_ratio(surf) == pytest.approx(0.04, rel=0.25)


def test_airborne_fraction_counts_isolated_grains():
    r = 1e-3
    ix = np.arange(20)
    g = np.stack(np.meshgrid(ix, ix, ix, indexing="ij"), axis=-1).reshape(-1, 3)
    bed = g * 2 * r * 0.999  # touching (slightly overlapping) spheres
    flying = np.array([[0.01 * k, 0.0, 0.2] for k in range(10)])
    pos = np.vstack([bed, flying])
    assert airborne_fraction(pos, np.full(len(pos), r)) == pytest.approx(10 / len(pos))
    assert airborne_fraction(bed, np.full(len(bed), r)) == 0.0


def test_flowing_fraction_is_zero_for_a_bed_turning_with_the_drum():
    pos, rad = drum_bed(30.0, 0.0, n=2000)
    omega = 2.0
    u, w = pos[:, 0] - DRUM_C[0], pos[:, 2] - DRUM_C[1]
    rigid = np.column_stack([omega * w, np.zeros_like(u), -omega * u])  # omega e_y x (u, 0, w)
    assert flowing_fraction(pos, rigid, DRUM_C, omega, 0.01) == 0.0
    # a surface layer sliding 0.1 m/s off that rotation: exactly its grains flow
    n = -u * math.sin(math.radians(30.0)) + w * math.cos(math.radians(30.0))
    top = n > -0.01
    slid = rigid.copy()
    slid[top, 0] -= 0.1
    assert flowing_fraction(pos, slid, DRUM_C, omega, 0.05) == pytest.approx(top.mean())
    # seen from a drum turning the other way, every grain moves off it
    assert flowing_fraction(pos, rigid, DRUM_C, -omega, 0.01) > 0.99


def test_shell_speed_ratio_reads_a_carried_bed_and_a_slipping_one():
    """1 for a bed turning with the drum (either way round), 0 for one at rest while the
    shell turns, about a half when the grains at the shell go at half its speed; the grains
    away from the shell do not count."""
    pos, rad = drum_bed(30.0, 0.0, n=3000)
    u, w = pos[:, 0] - DRUM_C[0], pos[:, 2] - DRUM_C[1]
    for omega in (2.0, -3.0):
        rigid = np.column_stack([omega * w, np.zeros_like(u), -omega * u])
        assert shell_speed_ratio(pos, rad, rigid, DRUM_C, DRUM_R, omega) == pytest.approx(1.0)
        assert shell_speed_ratio(pos, rad, rigid, DRUM_C, DRUM_R, -omega) == pytest.approx(-1.0)
        at_shell = np.hypot(u, w) >= DRUM_R - 1.5 * GRAIN_R
        inner_still = np.where(at_shell[:, None], rigid, 0.0)  # only the band moves: still 1
        assert shell_speed_ratio(pos, rad, inner_still, DRUM_C, DRUM_R, omega) == pytest.approx(1.0)
        assert shell_speed_ratio(pos, rad, 0.5 * rigid, DRUM_C, DRUM_R, omega) == pytest.approx(0.5)
    assert shell_speed_ratio(pos, rad, np.zeros_like(pos), DRUM_C, DRUM_R, 2.0) == 0.0
    assert math.isnan(shell_speed_ratio(pos, rad, np.zeros_like(pos), DRUM_C, DRUM_R, 0.0))


def test_near_wall_fraction_of_a_ring_and_a_bed():
    phi = np.linspace(0.0, 2.0 * math.pi, 200, endpoint=False)
    ring = np.column_stack([DRUM_C[0] + (DRUM_R - GRAIN_R) * np.cos(phi), np.zeros_like(phi),
                            DRUM_C[1] + (DRUM_R - GRAIN_R) * np.sin(phi)])
    assert near_wall_fraction(ring, np.full(200, GRAIN_R), DRUM_C, DRUM_R) == 1.0
    pos, rad = drum_bed(30.0, 0.0, n=5000)
    # a half-filled disc: the share within 6 radii of the shell is its annulus' share of the area
    band = 6.0 * GRAIN_R
    expected = 1.0 - ((DRUM_R - band) / (DRUM_R - GRAIN_R)) ** 2
    assert near_wall_fraction(pos, rad, DRUM_C, DRUM_R) == pytest.approx(expected, abs=0.02)


def test_the_mean_surface_keeps_an_s_shape_and_loses_the_roughness():
    """Snapshots of a coarse bed: grains 2 cm across on a 0.3 m chord, their tops a random
    grain's height apart. One snapshot's bend reads the roughness; the mean of 300 reads
    the shape underneath: 0 for a flat surface, 0.04 for n = A (s / s1)^3 (A = 0.8 cm,
    s1 = 0.12 m: 0.8 A over a 0.3 m chord, as in the test above)."""
    rng = np.random.default_rng(3)
    L, A, s1 = 0.3, 0.008, 0.12

    def snapshot(shape):
        s = np.sort(rng.uniform(-L / 2, L / 2, 15))
        n = shape(s) + rng.uniform(-0.01, 0.01, s.size)
        return DrumSurface(angle_deg=30.0, signed_angle_deg=30.0, offset_m=0.0, chord_m=L, window_s_m=(-L / 4, L / 4),
                           n_points=s.size, residual_rms_m=0.0, method="", surface_s_m=s, surface_n_m=n)

    flat, bent = MeanSurfaceProfile(), MeanSurfaceProfile()
    for _ in range(300):
        flat.add(snapshot(lambda s: 0.0 * s))
        bent.add(snapshot(lambda s: A * (s / s1) ** 3))
    single = float(np.median([surface_curvature_ratio(snapshot(lambda s: 0.0 * s)) for _ in range(50)]))
    assert single > 0.01  # one snapshot reads the roughness
    assert flat.curvature_ratio() < 0.2 * single
    # the bins' centres span 0.12-0.88 of the chord, 0.95 of the s1 the cubic is scaled by
    assert bent.curvature_ratio() == pytest.approx(0.8 * A / L * 0.95**3, rel=0.2)
    assert MeanSurfaceProfile().curvature_ratio() is None


def test_regime_from_flow_reads_mellmanns_forms():
    rng = np.random.default_rng(7)
    t = np.arange(400)
    # a bed at rest in the drum for 30 samples, then an avalanche of 10: slumping
    avalanching = np.where(t % 40 < 30, 0.0, 0.3)
    guess = regime_from_flow(avalanching, curvature=0.005)
    assert guess.regime == "slumping" and guess.avalanches == 10 and guess.quiet_fraction == pytest.approx(0.75)
    continuous = 0.2 + rng.normal(0.0, 0.02, t.size)
    assert regime_from_flow(continuous, curvature=0.004).regime == "rolling"
    assert regime_from_flow(continuous, curvature=0.05).regime == "cascading"
    flying = regime_from_flow(continuous, curvature=0.05, airborne=np.full(400, 0.1))
    assert flying.regime == "cataracting" and flying.airborne_fraction_median == pytest.approx(0.1)
    held = regime_from_flow(np.zeros(400), near_wall=np.full(400, 0.97))
    assert held.regime == "centrifuging"
    # a shell sliding under the bed: slipping, whatever else the grains do; a carried bed keeps its label
    slipping = regime_from_flow(avalanching, curvature=0.005, shell_speed=np.full(400, 0.05))
    assert slipping.regime == "slipping" and slipping.shell_speed_ratio_median == pytest.approx(0.05)
    assert "slipping if" in slipping.method and "slipping if" not in guess.method
    assert regime_from_flow(avalanching, curvature=0.005, shell_speed=np.full(400, 0.95)).regime == "slumping"
    assert regime_from_flow(np.zeros(400), near_wall=np.full(400, 0.97),
                            shell_speed=np.full(400, 1.0)).regime == "centrifuging"
    # quiet once only (a start-up, no recurring avalanches) is not slumping
    once = np.where(t < 150, 0.0, 0.25)
    assert regime_from_flow(once).regime == "rolling"
    # a flow that never stops is continuous however much it fluctuates
    assert regime_from_flow(0.15 + 0.1 * np.sin(t / 5.0)).regime == "rolling"
    with pytest.raises(ValueError):
        regime_from_flow([0.1, 0.2])


def test_a_series_too_short_to_block_gets_the_raw_standard_error_said_as_a_lower_bound():
    from engine.observables.drum import time_average

    values = [30.0, 31.0, 29.5, 30.5, 30.2, 29.8, 30.9, 29.1]
    avg = time_average(values)  # 8 samples, fewer than the 16 blocks blocking needs
    assert avg.mean == pytest.approx(np.mean(values))
    assert avg.sigma == pytest.approx(np.std(values, ddof=1) / np.sqrt(8)) and not avg.plateau
    assert "lower bound" in avg.method
