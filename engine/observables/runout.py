"""Run-out of a deposit along the channel (y from the back wall at y = 0).

Three measures, because experiments quote the front and DEM papers a mass quantile:

- `mass_quantile_runout`: the seed's L, "the channel length comprising 95% of the mass".
  Definition used here: the smallest length L such that the particles lying ENTIRELY in
  0 <= y <= L (front surface y + r <= L) carry at least `mass_fraction` of the total
  mass. Equivalently: sort particles by front surface y + r, accumulate mass, and L is
  the front surface of the particle at which the cumulative mass first reaches the
  fraction. A single particle gives y + r. Each particle's mass counts whole (it is in
  or out, never split). With `include_radius=False` the centres y are used instead (the
  particle's mass taken whole at its centre); the two differ by at most max(r).
- `furthest_surface`: max(y + r) over all particles.
- `connected_front`: max(y + r) over the cluster connected to the deposit through
  contacts (centre distance <= r_i + r_j + tolerance); grains that have detached ahead
  of the flow do not count.
"""

from __future__ import annotations

import numba
import numpy as np


def mass_quantile_runout(
    position_m: np.ndarray,
    radius_m: np.ndarray,
    mass_kg: np.ndarray,
    mass_fraction: float = 0.95,
    *,
    include_radius: bool = True,
) -> float:
    """Smallest L with at least `mass_fraction` of the mass wholly inside y <= L (see module doc)."""
    y = np.asarray(position_m)[:, 1] + (np.asarray(radius_m) if include_radius else 0.0)
    return mass_quantile(y, mass_kg, mass_fraction)


def mass_quantile(distance_m: np.ndarray, mass_kg: np.ndarray, mass_fraction: float) -> float:
    """The smallest distance d with at least `mass_fraction` of the mass at distances <= d,
    each particle's mass counted whole at its own distance (the run-out's and the heap's)."""
    if not 0.0 < mass_fraction <= 1.0:
        raise ValueError(f"mass_fraction must be in (0, 1], got {mass_fraction}")
    d = np.asarray(distance_m, dtype=np.float64)
    m = np.asarray(mass_kg, dtype=np.float64)
    if d.size == 0:
        raise ValueError("no particles")
    order = np.argsort(d, kind="stable")
    cum = np.cumsum(m[order])
    # relative slack so that a fraction hit exactly (e.g. 1 of 2 equal masses) is not missed
    k = int(np.searchsorted(cum, mass_fraction * cum[-1] * (1.0 - 1e-12), side="left"))
    return float(d[order[min(k, d.size - 1)]])


def furthest_surface(position_m: np.ndarray, radius_m: np.ndarray) -> float:
    """The largest particle front surface y + r."""
    return float(np.max(np.asarray(position_m)[:, 1] + np.asarray(radius_m)))


def connected_front(position_m: np.ndarray, radius_m: np.ndarray, contact_tolerance_m: float) -> float:
    """Furthest surface y + r of the cluster connected to the deposit at the back wall.

    The deposit is seeded by the particle whose back surface y - r is smallest, together
    with every particle touching the back wall (y - r <= tolerance). Two particles are
    connected when their centre distance is <= r_i + r_j + `contact_tolerance_m`, so a
    positive tolerance bridges the small gaps of a dilute flowing front. O(N log N):
    particles are sorted into cells of size 2 max(r) + tolerance, and a breadth-first
    search visits the 27 neighbouring cells of each reached particle (nine runs of three
    consecutive cells, found in a table of cell starts: DENSE_CELLS_PER_PARTICLE).
    """
    return float(np.nanmax(_connected_surface(position_m, radius_m, contact_tolerance_m)))


def connected_mask(position_m: np.ndarray, radius_m: np.ndarray, contact_tolerance_m: float) -> np.ndarray:
    """Boolean mask of the particles in the deposit's connected cluster (see connected_front)."""
    return ~np.isnan(_connected_surface(position_m, radius_m, contact_tolerance_m))


def _connected_surface(position_m, radius_m, contact_tolerance_m) -> np.ndarray:
    """y + r for the particles of the connected cluster, NaN for the others."""
    pos = np.ascontiguousarray(position_m, dtype=np.float64)
    r = np.ascontiguousarray(radius_m, dtype=np.float64)
    if r.size == 0:
        raise ValueError("no particles")
    back = pos[:, 1] - r
    seed = back <= contact_tolerance_m
    seed[int(np.argmin(back))] = True
    return np.where(cluster_mask(pos, r, contact_tolerance_m, seed), pos[:, 1] + r, np.nan)


def cluster_mask(position_m: np.ndarray, radius_m: np.ndarray, contact_tolerance_m: float,
                 seed: np.ndarray) -> np.ndarray:
    """Boolean mask of the particles connected through contacts (centre distance <= r_i +
    r_j + `contact_tolerance_m`) to any `seed` particle: the deposit of a scene that seeds it
    where its deposit is sure to be (the channel's back wall, a heap's axis)."""
    if contact_tolerance_m < 0.0:
        raise ValueError(f"contact_tolerance_m must be >= 0, got {contact_tolerance_m}")
    pos = np.ascontiguousarray(position_m, dtype=np.float64)
    r = np.ascontiguousarray(radius_m, dtype=np.float64)
    if r.size == 0:
        raise ValueError("no particles")
    return _bfs_cluster(pos, r, float(contact_tolerance_m), np.ascontiguousarray(seed, dtype=np.bool_),
                        DENSE_CELLS_PER_PARTICLE)


#: Cells a particle up to which the cluster search indexes its cells in a dense table (one
#: start offset a cell: a neighbour's cells are found in O(1)); a sparser domain (a long
#: channel with a small deposit) binary-searches the sorted cell keys instead. The dense
#: table made the at-rest check, which runs on the step loop's thread, 0.47 -> 0.05 ms at
#: N = 500 (docs/benchmarks.md, "Why the product path is as it is: the at-rest check's cell table").
DENSE_CELLS_PER_PARTICLE = 8


@numba.njit(cache=True, nogil=True)  # runs on the observers thread beside the step loop
def _bfs_cluster(pos, r, tol, seed, dense_cells_per_particle):
    """The particles reached from the `seed` ones through contacts (centre distance <=
    r_i + r_j + tol), breadth first over a cell grid (see connected_front)."""
    n = r.size
    cell = 2.0 * r.max() + tol
    lo = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = pos[:, a].min()
        dims[a] = np.int64((pos[:, a].max() - lo[a]) / cell) + 3  # +1 margin on each side
    # cell key of each particle, shifted by one so neighbours never go negative
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        ix = np.int64((pos[i, 0] - lo[0]) / cell) + 1
        iy = np.int64((pos[i, 1] - lo[1]) / cell) + 1
        iz = np.int64((pos[i, 2] - lo[2]) / cell) + 1
        key[i] = (ix * dims[1] + iy) * dims[2] + iz
    order = np.argsort(key, kind="mergesort")
    sorted_key = key[order]
    cells = dims[0] * dims[1] * dims[2]
    dense = cells <= dense_cells_per_particle * n + 1024
    start = np.zeros(cells + 1 if dense else 0, dtype=np.int64)
    if dense:  # the particles of cell c are order[start[c]:start[c + 1]]
        for i in range(n):
            start[key[i] + 1] += 1
        for c in range(cells):
            start[c + 1] += start[c]

    reached = np.zeros(n, dtype=np.bool_)
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for i in range(n):
        if seed[i]:
            reached[i] = True
            queue[tail] = i
            tail += 1
    while head < tail:
        i = queue[head]
        head += 1
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                # the cells dz = -1, 0, 1 have consecutive keys: one run of sorted particles
                k = key[i] + (dx * dims[1] + dy) * dims[2] - 1
                if dense:
                    s, e = start[k], start[k + 3]
                else:
                    s, e = np.searchsorted(sorted_key, k), np.searchsorted(sorted_key, k + 3)
                for q in range(s, e):
                    j = order[q]
                    if reached[j]:
                        continue
                    d2 = 0.0
                    for a in range(3):
                        d = pos[i, a] - pos[j, a]
                        d2 += d * d
                    reach = r[i] + r[j] + tol
                    if d2 <= reach * reach:
                        reached[j] = True
                        queue[tail] = j
                        tail += 1
    return reached
