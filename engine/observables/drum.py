"""The rotating drum (issue 27 section 3): axis along y through (x0, z0), z up, gravity -z.

From snapshots of a drum of inner radius R:
- `free_surface_angle`: the dynamic angle of repose, a line through the free surface
  over the middle of its chord;
- `time_average`: mean and standard error of a time series of angles, by block averaging;
- `flowing_layer_thickness_m`: the depth of the active layer on the drum's centre line;
- `flowing_fraction`, `surface_curvature_ratio`, `airborne_fraction`,
  `near_wall_fraction`, `shell_speed_ratio` and `regime_from_flow`: Mellmann's forms of
  motion (slipping, slumping, rolling, cascading, cataracting, centrifuging) from what the
  grains do.
Pure functions of arrays (positions m, radii m, velocities m/s), SI units. Only x and z
are used: the drum is treated as one cross-section, all y pooled.

Frame. u = x - x0, w = z - z0. A surface inclined at theta (positive when it rises
toward +x) has the along-surface unit vector e_s = (cos theta, sin theta) and the normal
e_n = (-sin theta, cos theta), pointing out of the bed; a point has s = p . e_s and
n = p . e_n. The foot of the perpendicular from the drum's centre to the surface line is
s = 0, so the surface's chord is -L/2 <= s <= L/2 with L = 2 sqrt(R^2 - n_0^2), n_0 the
line's offset from the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np
from scipy.spatial import cKDTree


def _plane(position_m: np.ndarray, centre_xz) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray(position_m, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError("positions must have shape (N, 3)")
    return pos[:, 0] - float(centre_xz[0]), pos[:, 2] - float(centre_xz[1])


def _rotate(u: np.ndarray, w: np.ndarray, theta: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(theta), math.sin(theta)
    return u * c + w * s, -u * s + w * c


def _highest_per_bin(s: np.ndarray, top: np.ndarray, width: float) -> np.ndarray:
    """Index of the grain with the largest `top` in each bin of `s` of the given width."""
    key = np.floor(s / width).astype(np.int64)
    order = np.lexsort((top, key))
    k = key[order]
    last = np.ones(k.size, dtype=bool)
    last[:-1] = k[1:] != k[:-1]
    return order[last]


@dataclass(frozen=True, eq=False)
class DrumSurface:
    """The fitted free surface of a drum (see `free_surface_angle`)."""

    #: the dynamic angle of repose, |theta|, degrees
    angle_deg: float
    #: theta, positive when the surface rises toward +x, degrees
    signed_angle_deg: float
    #: n_0: the line's distance from the drum's centre along e_n (negative below it), m
    offset_m: float
    #: L, the chord of the line across the drum, m
    chord_m: float
    #: the fit window along the surface, (s_lo, s_hi), m
    window_s_m: tuple[float, float]
    n_points: int
    #: rms of the fitted points' distances from the line, m
    residual_rms_m: float
    method: str
    #: all surface points on the chord in the final frame (s, n of the grain tops), m
    surface_s_m: np.ndarray = field(repr=False)
    surface_n_m: np.ndarray = field(repr=False)


def free_surface_angle(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    centre_xz,
    drum_radius_m: float,
    *,
    velocity_m_s: np.ndarray | None = None,
    max_speed_m_s: float | None = None,
    bin_width_m: float | None = None,
    window: tuple[float, float] = (0.25, 0.75),
    max_iterations: int = 20,
) -> DrumSurface:
    """Dynamic angle of repose: a straight line through the free surface over the chord's middle.

    Method (iterated to a fixed point). In the frame of the current line (angle theta,
    offset n_0; the first is horizontal through the highest grains near the centre) the
    along-surface coordinate s is binned (width `bin_width_m`, default 4 mean radii) and
    each bin's surface point is the top of its highest grain, (s_i, n_i + r_i). Points
    with window[0] <= (s + L/2) / L <= window[1] (default the middle half of the chord,
    25 % to 75 %, to stay off the walls where the bed meets the drum) are fitted by least
    squares, n = a + b s; the line turns by atan(b) and moves to n_0 = a cos(atan b);
    stop when |atan b| < 1e-9 rad. Binning along the surface's own direction keeps one
    surface point per bin at any angle. With `velocity_m_s` and `max_speed_m_s`, grains
    faster than that are left out (grains in free flight above a cataracting bed).
    Reference: the dynamic angle of repose of the rolling regime is the slope of this
    flat surface (Mellmann 2001, Powder Technol. 118:251); the middle-of-the-chord fit
    keeps out the wall zones, as for the heap (engine.observables.heap.angle_of_repose).
    """
    lo, hi = float(window[0]), float(window[1])
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"window must satisfy 0 <= lo < hi <= 1, got {window}")
    if not drum_radius_m > 0.0:
        raise ValueError(f"drum_radius_m must be > 0, got {drum_radius_m}")
    u, w = _plane(position_m, centre_xz)
    rad = np.asarray(radius_m, dtype=np.float64)
    if velocity_m_s is not None and max_speed_m_s is not None:
        slow = np.linalg.norm(np.asarray(velocity_m_s, dtype=np.float64), axis=1) <= max_speed_m_s
        u, w, rad = u[slow], w[slow], rad[slow]
    if u.size < 3:
        raise ValueError("fewer than three grains")
    width = 4.0 * float(rad.mean()) if bin_width_m is None else float(bin_width_m)
    R = float(drum_radius_m)

    theta = 0.0
    near = np.abs(u) <= 0.2 * R
    idx = _highest_per_bin(u[near], w[near] + rad[near], width) if near.any() else np.array([], dtype=np.int64)
    offset = float(np.median((w[near] + rad[near])[idx])) if idx.size else float(np.max(w + rad))
    for _ in range(max_iterations):
        s, n = _rotate(u, w, theta)
        half = math.sqrt(max(R * R - offset * offset, 0.0))
        surf = _highest_per_bin(s, n + rad, width)
        ss, sn = s[surf], (n + rad)[surf]
        s_lo, s_hi = -half + 2.0 * half * lo, -half + 2.0 * half * hi
        keep = (ss >= s_lo) & (ss <= s_hi)
        if np.count_nonzero(keep) < 3:
            raise ValueError("fewer than three surface points in the fit window")
        sk, nk = ss[keep], sn[keep]
        b = float(np.sum((sk - sk.mean()) * (nk - nk.mean())) / np.sum((sk - sk.mean()) ** 2))
        a = float(nk.mean() - b * sk.mean())
        turn = math.atan(b)
        theta += turn
        offset = a * math.cos(turn)
        if abs(turn) < 1e-9:
            break
    resid = nk - (a + b * sk)
    on_chord = np.abs(ss) <= half
    signed = math.degrees(theta)
    method = (f"highest grain per {width:.4g} m bin along the surface; least-squares line over "
              f"{lo:.0%}-{hi:.0%} of the chord L = {2 * half:.4g} m; iterated to a fixed point")
    return DrumSurface(angle_deg=abs(signed), signed_angle_deg=signed, offset_m=offset, chord_m=2.0 * half,
                       window_s_m=(s_lo, s_hi), n_points=int(keep.sum()),
                       residual_rms_m=float(np.sqrt(np.mean(resid**2))), method=method,
                       surface_s_m=ss[on_chord], surface_n_m=sn[on_chord])


@dataclass(frozen=True)
class BlockAverage:
    """Mean of a correlated series with its standard error (see `time_average`)."""

    mean: float
    sigma: float
    #: samples per block at the chosen level
    block_size: int
    n_blocks: int
    #: std / sqrt(n) of the raw series, which ignores the correlation
    naive_sigma: float
    #: whether the standard error levelled off before the blocks ran out
    plateau: bool
    method: str


def time_average(values, *, block_size: int | None = None, min_blocks: int = 16) -> BlockAverage:
    """Mean and standard error of a time series of snapshots (angles, thicknesses, ...).

    Snapshots of a drum are correlated, so std / sqrt(n) understates the error. Block
    averaging (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91:461): the series is averaged
    in consecutive blocks of b samples and sigma_b = std(block means, ddof=1) /
    sqrt(n_blocks), which grows with b until the blocks are longer than the correlation
    time and then levels off at the true standard error. With `block_size` that b is
    used. Otherwise b = 1, 2, 4, ... (pairwise averaging) while at least `min_blocks`
    blocks remain, and the first level whose next level is not larger by more than its
    own uncertainty, sigma_b / sqrt(2 (n_blocks - 1)), is taken (plateau True); if none,
    the last level (plateau False: the record is too short for the correlation time).
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size < 2:
        raise ValueError("need at least two finite values")
    mean = float(x.mean())
    naive = float(x.std(ddof=1) / math.sqrt(x.size))

    def level(b: int) -> tuple[float, int]:
        m = x[: (x.size // b) * b].reshape(-1, b).mean(axis=1)
        return float(m.std(ddof=1) / math.sqrt(m.size)), int(m.size)

    if block_size is not None:
        if not 1 <= block_size <= x.size // 2:
            raise ValueError(f"block_size must be in [1, {x.size // 2}], got {block_size}")
        sigma, nb = level(int(block_size))
        return BlockAverage(mean, sigma, int(block_size), nb, naive, True,
                            f"block average, {nb} blocks of {block_size} samples")
    levels = []
    b = 1
    while x.size // b >= max(min_blocks, 2):
        levels.append((b, *level(b)))
        b *= 2
    if not levels:  # fewer samples than min_blocks: no blocking, the raw series' error (a lower bound)
        return BlockAverage(mean, naive, 1, int(x.size), naive, False,
                            f"std / sqrt(n) of {x.size} samples, too few ({min_blocks} needed) to block: "
                            "a lower bound (the snapshots are correlated)")
    chosen, plateau = levels[-1], False
    for (b0, s0, n0), (_, s1, _) in pairwise(levels):
        if s1 <= s0 * (1.0 + 1.0 / math.sqrt(2.0 * (n0 - 1))):
            chosen, plateau = (b0, s0, n0), True
            break
    b0, s0, n0 = chosen
    return BlockAverage(mean, s0, int(b0), int(n0), naive, plateau,
                        f"Flyvbjerg-Petersen blocking, {n0} blocks of {b0} samples"
                        + ("" if plateau else " (no plateau: record too short)"))


@dataclass(frozen=True, eq=False)
class FlowingLayer:
    """The active layer on the drum's centre line (see `flowing_layer_thickness_m`)."""

    #: depth below the surface at which the downslope velocity changes sign, m
    thickness_m: float
    #: the depth of each bin's centre below the surface line, m
    depth_m: np.ndarray = field(repr=False)
    #: the mean downslope velocity of each bin, m/s (NaN where too few grains)
    downslope_velocity_m_s: np.ndarray = field(repr=False)
    method: str = ""


def flowing_layer_thickness_m(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    velocity_m_s: np.ndarray,
    centre_xz,
    surface: DrumSurface,
    *,
    slab_half_width_m: float | None = None,
    bin_m: float | None = None,
    min_per_bin: int = 3,
) -> FlowingLayer:
    """Thickness of the flowing layer: the depth where the downslope velocity changes sign.

    On the drum's centre line (s = 0, the perpendicular from the centre to the surface)
    the grains of the slab |s| <= `slab_half_width_m` (default 6 mean radii) are binned by
    depth d = n_0 - n below the fitted surface line (bins of `bin_m`, default 2 mean
    radii) and averaged, v_b = mean(v . e_down), e_down the downslope direction. The
    flowing layer moves down the slope (v > 0); below it the bed turns with the drum and
    moves up it (v < 0). delta = the depth of the first sign change from the surface,
    linearly interpolated between the bin centres (GDR MiDi 2004, Eur. Phys. J. E 14:341,
    rotating drums: the flowing layer over the solid-body rotation, its thickness where
    the mean velocity vanishes). 0 if the top bin already moves up, NaN if the slab never
    changes sign. Bins with fewer than `min_per_bin` grains are skipped.
    """
    if surface.signed_angle_deg == 0.0:
        raise ValueError("a horizontal surface has no downslope direction")
    u, w = _plane(position_m, centre_xz)
    rad = np.asarray(radius_m, dtype=np.float64)
    vel = np.asarray(velocity_m_s, dtype=np.float64)
    theta = math.radians(surface.signed_angle_deg)
    s, n = _rotate(u, w, theta)
    # the surface rises toward +s when theta > 0, so down the slope is -e_s
    sign = -1.0 if theta > 0.0 else 1.0
    v_down = sign * (vel[:, 0] * math.cos(theta) + vel[:, 2] * math.sin(theta))
    half = 6.0 * float(rad.mean()) if slab_half_width_m is None else float(slab_half_width_m)
    dz = 2.0 * float(rad.mean()) if bin_m is None else float(bin_m)
    slab = np.abs(s) <= half
    depth = surface.offset_m - n[slab]
    vd = v_down[slab]
    n_bins = max(math.ceil(max(float(depth.max()), 0.0) / dz), 1)
    b = np.floor(depth / dz).astype(np.int64)
    centres = (np.arange(n_bins) + 0.5) * dz
    profile = np.full(n_bins, np.nan)
    for k in range(n_bins):
        sel = b == k
        if np.count_nonzero(sel) >= min_per_bin:
            profile[k] = vd[sel].mean()
    good = np.flatnonzero(np.isfinite(profile))
    thickness = math.nan
    if good.size and profile[good[0]] <= 0.0:
        thickness = 0.0
    else:
        for k0, k1 in pairwise(good):
            if profile[k0] > 0.0 >= profile[k1]:
                f = profile[k0] / (profile[k0] - profile[k1])
                thickness = float(centres[k0] + f * (centres[k1] - centres[k0]))
                break
    method = (f"mean downslope velocity in {dz:.3g} m depth bins of the slab |s| <= {half:.3g} m on the centre line; "
              "depth of its first sign change below the surface")
    return FlowingLayer(thickness_m=thickness, depth_m=centres, downslope_velocity_m_s=profile, method=method)


def surface_curvature_ratio(surface: DrumSurface, window: tuple[float, float] = (0.1, 0.9)) -> float:
    """How far the free surface bends from a line: peak-to-peak of (cubic - line) over L.

    Over window[0] <= (s + L/2) / L <= window[1] of the chord (default 10 % to 90 %) a
    cubic and a straight line are fitted to the surface points; the ratio is
    (max - min of the cubic minus the line on that span) / L. A flat rolling surface
    gives the grain-scale roughness over L; the S-shaped surface of the cascading regime
    (Mellmann 2001, Powder Technol. 118:251) gives a few per cent or more.
    """
    L = surface.chord_m
    s, n = surface.surface_s_m, surface.surface_n_m
    keep = (s >= -L / 2 + window[0] * L) & (s <= -L / 2 + window[1] * L)
    if np.count_nonzero(keep) < 5:
        raise ValueError("fewer than five surface points in the window")
    return _bend(s[keep], n[keep]) / L


def _bend(s: np.ndarray, n: np.ndarray) -> float:
    """Peak-to-peak of the least-squares cubic minus the least-squares line through (s, n)."""
    grid = np.linspace(s.min(), s.max(), 200)
    bend = np.polyval(np.polyfit(s, n, 3), grid) - np.polyval(np.polyfit(s, n, 1), grid)
    return float(bend.max() - bend.min())


class MeanSurfaceProfile:
    """The free surface's shape averaged over the snapshots of a steady window.

    One snapshot's surface is a grain's roughness high: in a drum a few tens of grains
    across, surface_curvature_ratio of a single flat surface reads 0.03, as much as an
    S-shape. Averaged over many snapshots, in `bins` bins of x = (s + L/2) / L over
    `window` of the chord, the height above each snapshot's fitted line, (n - n_0) / L,
    keeps the shape the surface holds and loses the roughness that moves."""

    def __init__(self, bins: int = 20, window: tuple[float, float] = (0.1, 0.9)):
        self.edges = np.linspace(window[0], window[1], bins + 1)
        self.sums = np.zeros(bins)
        self.counts = np.zeros(bins, dtype=np.int64)

    def add(self, surface: DrumSurface) -> None:
        L = surface.chord_m
        if not L > 0.0:
            return
        x = (surface.surface_s_m + 0.5 * L) / L
        k = np.searchsorted(self.edges, x, side="right") - 1
        inside = (k >= 0) & (k < self.sums.size)
        np.add.at(self.sums, k[inside], (surface.surface_n_m[inside] - surface.offset_m) / L)
        np.add.at(self.counts, k[inside], 1)

    def curvature_ratio(self) -> float | None:
        """The bend (surface_curvature_ratio's measure) of the mean profile; None with fewer
        than five bins filled."""
        filled = self.counts > 0
        if np.count_nonzero(filled) < 5:
            return None
        centres = 0.5 * (self.edges[:-1] + self.edges[1:])
        return _bend(centres[filled], self.sums[filled] / self.counts[filled])


def airborne_fraction(position_m: np.ndarray, radius_m: np.ndarray, *, gap_m: float | None = None) -> float:
    """Fraction of grains touching no other grain: d_nn - r_i - r_max > gap.

    d_nn is the distance to the nearest other centre (scipy.spatial.cKDTree), r_max the
    largest radius, gap (default half the mean radius) the clearance that counts as not
    touching. Exact for equal spheres; for a size mix it counts only grains that cannot
    touch even the largest neighbour (an undercount). A grain resting on the wall alone is
    counted airborne: rare in a filled drum. The free-flight grains of the cataracting
    regime are the ones this counts.
    """
    pos = np.asarray(position_m, dtype=np.float64)
    rad = np.asarray(radius_m, dtype=np.float64)
    if rad.size < 2:
        raise ValueError("need at least two grains")
    gap = 0.5 * float(rad.mean()) if gap_m is None else float(gap_m)
    d, _ = cKDTree(pos).query(pos, k=2)
    return float(np.mean(d[:, 1] - rad - rad.max() > gap))


def flowing_fraction(position_m: np.ndarray, velocity_m_s: np.ndarray, centre_xz, omega_rad_s: float,
                     threshold_m_s: float) -> float:
    """Fraction of grains moving off the drum's solid-body rotation faster than `threshold_m_s`.

    The drum turns about y at omega; a grain carried with it has v = omega x (r - c), i.e.
    (omega w, -omega u) in the (x, z) cross-section (u, w its offsets from the axis). A grain
    counts as flowing when |(v_x - omega w, v_z + omega u)| > threshold: the grains of an
    avalanche or of the surface layer, not those lifted with the bed. y is left out (the
    drum's axis: no flow along it on average)."""
    u, w = _plane(position_m, centre_xz)
    vel = np.asarray(velocity_m_s, dtype=np.float64)
    if u.size == 0:
        raise ValueError("no grains")
    rel = np.hypot(vel[:, 0] - omega_rad_s * w, vel[:, 2] + omega_rad_s * u)
    return float(np.mean(rel > threshold_m_s))


def near_wall_fraction(position_m: np.ndarray, radius_m: np.ndarray, centre_xz, drum_radius_m: float,
                       *, layers: float = 3.0) -> float:
    """Fraction of grains whose centres lie within `layers` mean diameters of the shell."""
    u, w = _plane(position_m, centre_xz)
    return float(np.mean(_at_shell(np.hypot(u, w), radius_m, drum_radius_m, layers)))


def _at_shell(rho: np.ndarray, radius_m: np.ndarray, drum_radius_m: float, diameters: float) -> np.ndarray:
    """The grains whose centres, rho from the axis, lie within `diameters` mean diameters of the shell."""
    return rho >= drum_radius_m - 2.0 * diameters * float(np.mean(radius_m))


def shell_speed_ratio(position_m: np.ndarray, radius_m: np.ndarray, velocity_m_s: np.ndarray, centre_xz,
                      drum_radius_m: float, omega_rad_s: float, *, band_diameters: float = 0.75) -> float:
    """How fast the grains at the shell go with it: sum(v . t) / sum(|omega| rho) over the grains
    whose centres lie within `band_diameters` mean diameters of the shell (those touching it:
    a centre sits one radius in), t the shell's direction of motion at the grain, rho its
    distance from the axis.

    1 for a bed carried by its wall (rolling, cascading, cataracting, centrifuging: the grains
    at the shell turn with it); near 0 for a bed the wall slides under (Mellmann's slipping,
    a smooth wall); in between while it sticks and slips (surging). NaN when no grain is
    at the shell or the drum stands still."""
    u, w = _plane(position_m, centre_xz)
    vel = np.asarray(velocity_m_s, dtype=np.float64)
    rho = np.hypot(u, w)
    band = _at_shell(rho, radius_m, drum_radius_m, band_diameters)
    if not band.any() or omega_rad_s == 0.0:
        return math.nan
    # the shell's velocity at (u, w) is omega e_y x (u, 0, w) = omega (w, -u): t rho = sign(omega) (w, -u)
    sign = math.copysign(1.0, omega_rad_s)
    along = vel[band, 0] * sign * w[band] - vel[band, 2] * sign * u[band]  # (v . t) rho
    return float(np.sum(along / rho[band]) / (abs(omega_rad_s) * np.sum(rho[band])))


@dataclass(frozen=True)
class RegimeGuess:
    """A regime label and the measurements behind it (see `regime_from_flow`)."""

    regime: str
    #: share of the window's samples in which (almost) no grain flows: the bed at rest in
    #: the drum between avalanches
    quiet_fraction: float
    #: how many times the flow started again after a quiet spell
    avalanches: int
    flowing_fraction_median: float
    #: the bend of the window's mean surface, over its chord
    curvature_ratio: float | None
    airborne_fraction_median: float | None
    near_wall_fraction_median: float | None
    method: str
    #: how fast the grains at the shell go with it (shell_speed_ratio), the window's median
    shell_speed_ratio_median: float | None = None


def regime_from_flow(
    flowing,
    *,
    curvature: float | None = None,
    airborne=None,
    near_wall=None,
    shell_speed=None,
    quiet_level: float = 0.02,
    quiet_share: float = 0.2,
    curvature_threshold: float = 0.02,
    airborne_threshold: float = 0.02,
    wall_share: float = 0.9,
    slip_ratio: float = 0.5,
) -> RegimeGuess:
    """The form of motion of Mellmann 2001 (Powder Technol. 118:251) from what the grains do.

    Mellmann's forms are kinematic: slumping is a bed lifted with the wall that avalanches
    now and then (the surface flow stops between avalanches), rolling a continuous flow of a
    flat surface layer, cascading the same with a curved (kidney-shaped) surface,
    cataracting grains thrown into free flight, centrifuging the bed turning with the wall,
    slipping a bed that the wall slides under (a smooth wall: the bed is barely lifted).
    So, per sample of the steady window: the share of grains flowing off the solid-body
    rotation (flowing_fraction), the surface's bend (surface_curvature_ratio), the share of
    grains touching nothing (airborne_fraction), of grains at the shell
    (near_wall_fraction) and how fast those at the shell go with it (shell_speed_ratio). In
    this order, the first that applies:
      - centrifuging: the median near-wall share >= `wall_share` and the median flowing
        share below `quiet_level`;
      - slipping: the grains at the shell go with it at under `slip_ratio` of its speed
        (median over the window);
      - cataracting: the median airborne share > `airborne_threshold`;
      - slumping: at least `quiet_share` of the samples are quiet (flowing share below
        `quiet_level`) and the flow restarts at least twice (two avalanches seen);
      - cascading: continuous flow and a mean surface bent > `curvature_threshold`;
      - rolling: continuous flow, a flat surface.
    The thresholds are this module's choices, not Mellmann's numbers; the measurements come
    back with the label. The samples must be closer than an avalanche's duration (the
    output interval) for the quiet spells of slumping to show. Without `shell_speed`
    slipping is not told apart (an older caller's label is unchanged).
    """
    f = np.asarray(flowing, dtype=np.float64).ravel()
    f = f[np.isfinite(f)]
    if f.size < 3:
        raise ValueError("need at least three samples")

    def median(series):
        if series is None:
            return None
        x = np.asarray(series, dtype=np.float64).ravel()
        x = x[np.isfinite(x)]
        return float(np.median(x)) if x.size else None

    quiet = f < quiet_level
    quiet_frac = float(quiet.mean())
    restarts = int(np.count_nonzero(quiet[:-1] & ~quiet[1:]))
    med_f, med_a, med_w, med_s = float(np.median(f)), median(airborne), median(near_wall), median(shell_speed)
    med_c = None if curvature is None or not math.isfinite(curvature) else float(curvature)
    if med_w is not None and med_w >= wall_share and med_f < quiet_level:
        regime = "centrifuging"
    elif med_s is not None and med_s < slip_ratio:
        regime = "slipping"
    elif med_a is not None and med_a > airborne_threshold:
        regime = "cataracting"
    elif quiet_frac >= quiet_share and restarts >= 2:
        regime = "slumping"
    elif med_c is not None and med_c > curvature_threshold:
        regime = "cascading"
    else:
        regime = "rolling"
    slipping = "" if shell_speed is None else (f"slipping if the grains at the shell go with it at < {slip_ratio:g} "
                                               f"of its speed; ")
    method = (f"kinematic: grains off the solid-body rotation per sample; centrifuging if >= {wall_share:g} at the "
              f"shell and < {quiet_level:g} flowing; {slipping}cataracting if > {airborne_threshold:g} airborne; slumping if "
              f">= {quiet_share:g} of samples have < {quiet_level:g} flowing and the flow restarts twice; cascading "
              f"if the window's mean surface bends > {curvature_threshold:g} of its chord; else rolling")
    return RegimeGuess(regime=regime, quiet_fraction=quiet_frac, avalanches=restarts, flowing_fraction_median=med_f,
                       curvature_ratio=med_c, airborne_fraction_median=med_a,
                       near_wall_fraction_median=med_w, method=method, shell_speed_ratio_median=med_s)
