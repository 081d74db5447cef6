"""Width-averaged coarse-grained density and velocity fields on a (y, z) grid (seed eq. 4).

Kernel: the 3D Gaussian phi(r) = exp(-|r|^2 / (2 w^2)) / ((2 pi)^{3/2} w^3), which is the
product of three 1D Gaussians. Averaging over the channel width (x in [0, width]) a
kernel that keeps each particle's mass inside the channel leaves 1 / width from the x
factor, whatever the particle's x: the mass a Gaussian would put behind a side wall
(erf tails, 16% for a grain touching the wall with w = r) is given back to the channel
rather than lost. So
    rho(y, z) = (1 / width) sum_i m_i g(y - y_i) g(z - z_i),
    p(y, z)   = (1 / width) sum_i m_i v_i g(y - y_i) g(z - z_i),   v = p / rho,
with g the 1D Gaussian of width w, cut off at |y - y_i| <= c w and |z - z_i| <= c w (a
square, separable cut-off; c = `cutoff_multiple`, default 3).

Normalisation, per particle and per axis: the cut-off kernel's values at the grid nodes
are divided by their trapezoidal-rule sum over the grid, so that each particle's
density integrates (trapezoidal rule on this grid) to exactly m_i / width, and the
field's integral times the width is the total mass to round-off. This also gives back
the mass a kernel would put below the floor or beyond the grid's ends; away from them,
and for spacing <= w / 2, the normaliser equals the continuous one, erf(c / sqrt 2) per
axis, to a few 1e-3 relative (the quadrature error of the kernel's jump at the cut-off,
about spacing x g(c w) per axis). Particles whose centre lies outside the grid are
not deposited.

Velocity is p / rho where rho > `min_density_kg_m3` (a guard against dividing by the
kernel's vanishing tails), NaN elsewhere. For physically meaningful masks (e.g. the peak
table) use a threshold relative to the bulk density instead.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np


class CoarseFields(NamedTuple):
    """Width-averaged fields on the (z, y) grid, each shaped (Nz, Ny)."""

    density_kg_m3: np.ndarray
    vy_m_s: np.ndarray
    vz_m_s: np.ndarray


def default_grid(length_m: float, height_m: float, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid nodes (y_m, z_m) spanning [0, length_m] x [0, height_m], ends included.

    The node count per axis is ceil(extent / spacing) + 1, so the actual spacing is at
    most `spacing_m` and the grid covers the channel exactly.
    """
    if not (length_m > 0.0 and height_m > 0.0 and spacing_m > 0.0):
        raise ValueError("length_m, height_m and spacing_m must be > 0")
    ny = int(math.ceil(length_m / spacing_m - 1e-9)) + 1
    nz = int(math.ceil(height_m / spacing_m - 1e-9)) + 1
    return np.linspace(0.0, length_m, ny), np.linspace(0.0, height_m, nz)


def gaussian_fields(
    position_m: np.ndarray,
    velocity_m_s: np.ndarray,
    mass_kg: np.ndarray,
    y_m: np.ndarray,
    z_m: np.ndarray,
    width_m: float,
    w_m: float,
    cutoff_multiple: float = 3.0,
    min_density_kg_m3: float = 1e-6,
) -> CoarseFields:
    """Width-averaged density and mass-weighted velocity (see module doc) on nodes y_m x z_m."""
    y_nodes = np.ascontiguousarray(y_m, dtype=np.float64)
    z_nodes = np.ascontiguousarray(z_m, dtype=np.float64)
    for name, nodes in (("y_m", y_nodes), ("z_m", z_nodes)):
        if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0.0):
            raise ValueError(f"{name} must be strictly increasing with at least 2 nodes")
    if not (width_m > 0.0 and w_m > 0.0 and cutoff_multiple > 0.0):
        raise ValueError("width_m, w_m and cutoff_multiple must be > 0")
    pos = np.ascontiguousarray(position_m, dtype=np.float64)
    vel = np.ascontiguousarray(velocity_m_s, dtype=np.float64)
    m = np.ascontiguousarray(mass_kg, dtype=np.float64)
    rho, py, pz = _deposit(pos, vel, m, y_nodes, z_nodes, float(w_m), float(cutoff_multiple),
                           _trapezoid_weights(y_nodes), _trapezoid_weights(z_nodes))
    rho /= width_m
    dense = rho > min_density_kg_m3
    with np.errstate(invalid="ignore", divide="ignore"):
        vy = np.where(dense, py / (rho * width_m), np.nan)
        vz = np.where(dense, pz / (rho * width_m), np.nan)
    return CoarseFields(rho, vy, vz)


def _trapezoid_weights(nodes: np.ndarray) -> np.ndarray:
    """Quadrature weights of the trapezoidal rule on (possibly uneven) nodes."""
    gaps = np.diff(nodes)
    weights = np.zeros_like(nodes)
    weights[:-1] += gaps / 2.0
    weights[1:] += gaps / 2.0
    return weights


@numba.njit(cache=True)
def _axis_kernel(centre, nodes, quad, w, reach):
    """First node index and the normalised 1D kernel values of one particle on one axis."""
    j0 = np.searchsorted(nodes, centre - reach, side="left")
    j1 = np.searchsorted(nodes, centre + reach, side="right")
    values = np.empty(j1 - j0)
    total = 0.0
    for j in range(j0, j1):
        u = (nodes[j] - centre) / w
        values[j - j0] = math.exp(-0.5 * u * u)
        total += values[j - j0] * quad[j]
    if total > 0.0:
        values /= total
    return j0, values


@numba.njit(cache=True, nogil=True)  # runs on the observers thread beside the step loop
def _deposit(pos, vel, m, y_nodes, z_nodes, w, cutoff, quad_y, quad_z):
    """Unscaled sums (times width): sum m g g, sum m v_y g g, sum m v_z g g."""
    ny, nz = y_nodes.size, z_nodes.size
    rho = np.zeros((nz, ny))
    py = np.zeros((nz, ny))
    pz = np.zeros((nz, ny))
    reach = cutoff * w
    for i in range(m.size):
        y, z = pos[i, 1], pos[i, 2]
        if y < y_nodes[0] or y > y_nodes[-1] or z < z_nodes[0] or z > z_nodes[-1]:
            continue
        jy, gy = _axis_kernel(y, y_nodes, quad_y, w, reach)
        jz, gz = _axis_kernel(z, z_nodes, quad_z, w, reach)
        for a in range(gz.size):
            for b in range(gy.size):
                mg = m[i] * gz[a] * gy[b]
                rho[jz + a, jy + b] += mg
                py[jz + a, jy + b] += mg * vel[i, 1]
                pz[jz + a, jy + b] += mg * vel[i, 2]
    return rho, py, pz
