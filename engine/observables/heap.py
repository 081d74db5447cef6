"""The heap of a lifting-cylinder test on a floor at z = 0 (issue 27 section 3).

A cylinder of grains is lifted and the grains spread into a heap around the cylinder's
axis, the vertical line through `centre_xy`. Everything here is a pure function of one
snapshot (positions in m, radii in m, masses in kg; z up):

- `axisymmetric_profile`: the free surface h(r) in annuli around the axis;
- `runout_radius_m`: the radius enclosing a mass fraction (95 % by default);
- `edge_radius_m`: the edge of the deposit, the outermost reach of the grains connected
  to the heap's core through contacts (the extent Lube et al. 2004 measure);
- `final_height_m`: the top of the heap;
- `angle_of_repose`: the flank's slope, fitted in azimuthal sectors, with its scatter;
- `aspect_ratio`: a = H0 / R0 of the initial column (Lube et al. 2004).

Surface definition used throughout: the surface at a place is the TOP of the highest grain
there, z_i + r_i (a stated percentile of z + r can replace the maximum in the profile).
Why the top of the highest grain and not the solid-fraction threshold of profiles.py: a
heap has no channel width to average over, and on a dense flank the highest grain per bin
sits a near-constant fraction of a radius below the geometric surface, an offset that
moves the intercept of a straight-line fit but not its slope (the angle). Isolated grains
that rolled away lie beyond the foot and are cut out of the fit by its height window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .runout import cluster_mask, mass_quantile


def _radial(position_m: np.ndarray, centre_xy) -> tuple[np.ndarray, np.ndarray]:
    """Distance from the axis and azimuth in (-pi, pi] of each particle centre."""
    pos = np.asarray(position_m, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError("positions must have shape (N, 3)")
    dx = pos[:, 0] - float(centre_xy[0])
    dy = pos[:, 1] - float(centre_xy[1])
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def _highest_per_key(key: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Index of the largest `value` within each distinct `key` (keys in increasing order)."""
    order = np.lexsort((value, key))  # by key, then by value
    k = key[order]
    last = np.ones(k.size, dtype=bool)
    last[:-1] = k[1:] != k[:-1]
    return order[last]


def axisymmetric_profile(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    centre_xy,
    bin_width_m: float,
    *,
    r_max_m: float | None = None,
    percentile: float = 100.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Free-surface height h(r) in annuli of width `bin_width_m` around the axis.

    Returns (r_centres_m, h_m): annulus b spans [b dr, (b + 1) dr) in the distance r of the
    particle centres from the axis, out to `r_max_m` (default: the furthest centre), and
    h_b = P_q{ z_i + r_i : r_i in annulus b }, the `percentile` q of the grain tops (100,
    the default, is the top of the highest grain). Annuli with no grain give NaN, so that a
    gap is not read as a surface at the floor. Azimuthally pooled: for an axisymmetric
    heap this is h(r) of the deposit (Lube et al. 2004, J. Fluid Mech. 508:175, measure
    the same central height h and run-out radius of the final profile).
    """
    if not bin_width_m > 0.0:
        raise ValueError(f"bin_width_m must be > 0, got {bin_width_m}")
    if not 0.0 < percentile <= 100.0:
        raise ValueError(f"percentile must be in (0, 100], got {percentile}")
    r, _ = _radial(position_m, centre_xy)
    top = np.asarray(position_m, dtype=np.float64)[:, 2] + np.asarray(radius_m, dtype=np.float64)
    reach = float(r.max()) if r_max_m is None else float(r_max_m)
    n_bins = max(math.ceil(reach / bin_width_m), 1)
    edges = np.arange(n_bins + 1) * bin_width_m
    centres = 0.5 * (edges[1:] + edges[:-1])
    height = np.full(n_bins, np.nan)
    b = np.floor(r / bin_width_m).astype(np.int64)
    inside = b < n_bins
    for k in np.unique(b[inside]):
        height[k] = np.percentile(top[inside][b[inside] == k], percentile)
    return centres, height


def runout_radius_m(
    position_m: np.ndarray,
    mass_kg: np.ndarray,
    centre_xy,
    fraction: float = 0.95,
    *,
    radius_m: np.ndarray | None = None,
) -> float:
    """Smallest radius R with at least `fraction` of the mass within R of the axis.

    R_q = min{ R : sum_{i: r_i <= R} m_i >= q sum_i m_i }, each grain counted whole at its
    centre (or at its outer edge r_i + radius_i when `radius_m` is given), the axisymmetric
    twin of runout.mass_quantile_runout. Why a mass quantile and not the furthest grain:
    single grains that bounce away set the furthest grain, not the deposit (the seed's
    "95% of the mass" run-out; Lube et al. 2004 measure the deposit's edge r_inf).
    For a uniform disc of radius R0, R_q = R0 sqrt(q).
    """
    r, _ = _radial(position_m, centre_xy)
    if radius_m is not None:
        r = r + np.asarray(radius_m, dtype=np.float64)
    return mass_quantile(r, mass_kg, fraction)


def edge_radius_m(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    centre_xy,
    contact_tolerance_m: float,
) -> float:
    """The deposit's edge: max(r_i + radius_i) over the grains connected through contacts
    (centre distance <= radius_i + radius_j + `contact_tolerance_m`) to those within one
    grain radius of the one nearest the axis.

    Why: Lube et al. 2004 (J. Fluid Mech. 508:175) report the deposit's final radius r_inf,
    its edge, not a mass quantile; single grains that rolled away from the heap lie beyond
    it, apart from the deposit, and do not move it. A heap's rim is a sparse single layer
    whose grains need not touch: the cylinder_lift kind takes a tolerance of one diameter
    (a gap of a grain or more ends the deposit, as at the channel's toe,
    profiles.deposit_toe_m). For a disc of touching grains of radius R0, the edge is R0.
    """
    r, _ = _radial(position_m, centre_xy)
    rad = np.asarray(radius_m, dtype=np.float64)
    if r.size == 0:
        raise ValueError("no particles")
    seed = r <= r.min() + float(rad.max())
    reached = cluster_mask(position_m, rad, contact_tolerance_m, seed)
    return float(np.max((r + rad)[reached]))


def final_height_m(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    centre_xy=None,
    *,
    axis_radius_m: float | None = None,
) -> float:
    """Height of the heap: H = max(z_i + r_i), the top of the highest grain.

    With `centre_xy` and `axis_radius_m` only grains whose centre lies within
    `axis_radius_m` of the axis count, the central height h_inf of Lube et al. (2004,
    J. Fluid Mech. 508:175) rather than a grain resting high on the flank of a
    non-axisymmetric deposit. 0 if no grain is near the axis (the floor).
    """
    pos = np.asarray(position_m, dtype=np.float64)
    top = pos[:, 2] + np.asarray(radius_m, dtype=np.float64)
    if axis_radius_m is not None:
        if centre_xy is None:
            raise ValueError("axis_radius_m needs centre_xy")
        r, _ = _radial(pos, centre_xy)
        top = top[r <= axis_radius_m]
    return float(top.max()) if top.size else 0.0


def aspect_ratio(h0_m: float, r0_m: float) -> float:
    """a = H0 / R0, the initial column's height over its radius (Lube et al. 2004, J. Fluid
    Mech. 508:175, the one parameter their run-out and height laws depend on)."""
    if not (h0_m > 0.0 and r0_m > 0.0):
        raise ValueError(f"h0 and r0 must be > 0, got {h0_m}, {r0_m}")
    return float(h0_m) / float(r0_m)


@dataclass(frozen=True)
class ReposeFit:
    """The fitted angle of repose of a heap (see `angle_of_repose`)."""

    angle_deg: float
    #: standard error over sectors, std(angles, ddof=1) / sqrt(n_sectors_used)
    sigma_deg: float
    #: one angle per sector that had enough surface points (NaN for the others)
    sector_angles_deg: tuple[float, ...]
    #: the fit window in height, (z_lo, z_hi) in m: window fractions times the height
    window_m: tuple[float, float]
    #: the heap height the window fractions multiply, m
    height_m: float
    n_sectors_used: int
    method: str


def angle_of_repose(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    centre_xy,
    *,
    n_sectors: int = 8,
    bin_width_m: float | None = None,
    window: tuple[float, float] = (0.2, 0.8),
    height_m: float | None = None,
    min_points: int = 3,
    base_m: float = 0.0,
) -> ReposeFit:
    """Angle of repose of the heap's flank, mean over azimuthal sectors with its standard error.

    Method. The azimuth is split into `n_sectors` equal sectors. In each, the distance r
    from the axis is binned (width `bin_width_m`, default 4 mean radii) and the surface
    point of a bin is the highest grain of that bin: (r_i, z_i + r_i) of the grain with the
    largest top (its own r, not the bin centre, so the points carry no binning offset).
    Only surface points with b + window[0] (H - b) <= z + r <= b + window[1] (H - b) are
    kept (default 20 % to 80 % of the height H, `height_m` or else final_height_m, above the
    base b, `base_m`, default the floor): the rounded top and the curved foot are left out.
    A base of one grain diameter leaves out the layer one grain thick that a collapse of
    rolling spheres spreads far beyond the heap, which would otherwise flatten the fit. A least-squares line h = a - r tan(theta) through them gives
    the sector's angle theta = atan(-slope). The result is the mean over the sectors with at
    least `min_points` points, and sigma = std(theta_s, ddof=1) / sqrt(n_s), the standard
    error over sectors: it measures the azimuthal scatter of the heap (and the sampling of
    its surface), not a systematic bias of the surface definition. NaN angle and sigma if
    fewer than two sectors could be fitted.

    Reference: a straight line through the upper edge of the pile, away from its apex and
    its toe, is the usual reading of a heap's angle (e.g. Sunday et al. 2020, MNRAS
    498:1062, who leave out the tail ends and the centre of the pile's edge; taken from a
    secondary summary, not checked against the paper). The sectors are this module's
    choice: they turn the heap's azimuthal scatter into an uncertainty.
    """
    if n_sectors < 1:
        raise ValueError(f"n_sectors must be >= 1, got {n_sectors}")
    lo, hi = (float(window[0]), float(window[1]))
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"window must satisfy 0 <= lo < hi <= 1, got {window}")
    pos = np.asarray(position_m, dtype=np.float64)
    rad = np.asarray(radius_m, dtype=np.float64)
    r, phi = _radial(pos, centre_xy)
    top = pos[:, 2] + rad
    width = 4.0 * float(rad.mean()) if bin_width_m is None else float(bin_width_m)
    if not width > 0.0:
        raise ValueError(f"bin_width_m must be > 0, got {width}")
    height = float(top.max()) if height_m is None else float(height_m)
    z_lo, z_hi = base_m + lo * (height - base_m), base_m + hi * (height - base_m)

    sector = np.minimum(((phi + math.pi) / (2.0 * math.pi) * n_sectors).astype(np.int64), n_sectors - 1)
    rbin = np.floor(r / width).astype(np.int64)
    key = sector * (int(rbin.max()) + 1) + rbin
    surface = _highest_per_key(key, top)
    s_sector, s_r, s_top = sector[surface], r[surface], top[surface]
    keep = (s_top >= z_lo) & (s_top <= z_hi)

    angles = np.full(n_sectors, np.nan)
    for s in range(n_sectors):
        sel = keep & (s_sector == s)
        if np.count_nonzero(sel) < max(min_points, 2):
            continue
        rs, hs = s_r[sel], s_top[sel]
        slope = np.sum((rs - rs.mean()) * (hs - hs.mean())) / np.sum((rs - rs.mean()) ** 2)
        angles[s] = math.degrees(math.atan(-slope))
    good = angles[np.isfinite(angles)]
    n = good.size
    mean = float(good.mean()) if n >= 2 else math.nan
    sigma = float(good.std(ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
    method = (f"{n_sectors} azimuthal sectors; surface = top of the highest grain per radial bin of "
              f"{width:.4g} m; least-squares h = a - r tan(theta) over {lo:.0%}-{hi:.0%} of H = "
              f"{height:.4g} m" + (f" above a base of {base_m:.4g} m" if base_m else "") + "; mean over sectors, sigma = std/sqrt(n) over {n} sectors")
    return ReposeFit(angle_deg=mean, sigma_deg=sigma, sector_angles_deg=tuple(float(a) for a in angles),
                     window_m=(z_lo, z_hi), height_m=height, n_sectors_used=int(n), method=method)
