"""A dense column built geometrically: sequential deposition (drop and roll), no dynamics.

Method (Visscher & Bolsterli, Nature 239, 504, 1972; Jullien & Meakin, Europhys. Lett. 4,
1385, 1987): spheres are deposited one at a time, each at a uniformly random (x, y) in the
footprint. It falls vertically to its first contact (the floor or an earlier sphere) and
then rolls down without overlapping anything, with the earlier spheres fixed, until it
finds a stable place: on the floor, or in a pocket on three supports (walls count as
supports). The roll is a projected steepest descent: gravity projected onto the cone its
contacts allow (walls and spheres within ACTIVE gaps; a non-negative least squares over
up to three of them) gives the direction, a step along it is pushed back out of any new
overlap (along the centre line, to PUSH gaps) and inside the walls, and it is taken only if
the result is overlap-free and lower, otherwise halved. On one support the sphere slides
over its surface (the roll), on two along their common circle; it rests where the upward
vertical is a non-negative sum of its contact normals (held: three supports, the floor, or
walls), or once no step of 1e-3 R lowers it (tests/engine/test_packing.py checks that every
sphere is held). Because only overlap-free positions are ever accepted, the packing has no
overlap at all; every sphere keeps a gap of `gap_m` (default 0.1% of the smallest radius)
from the others, walls and floor touching.

Expected solid fraction: about 0.58 for monodisperse spheres in the bulk (Visscher and
Bolsterli's 0.582; Jullien and Meakin's 0.5815; 0.586 measured in the core of a box 15
diameters wide), below random close packing (0.64) because each sphere stops in the first
stable pocket it rolls into and those below never rearrange; flat walls lower the bulk
average near them, as in a poured column. A poured column's core settles to about 0.60.

Then, for a column (engine.column, run.settling.packing "deposited"), every height above
the floor is stretched by COLUMN_STRETCH (z -> floor + s (z - floor): gaps only open), so
that the settling starts with a short fall: the packing lands on itself and its impacts
compact it as a pour's do. As deposited (s = 1) the column is a quasi-static packing: 3%
taller than a poured one, with 0.4 contacts more per sphere and a fifth less normal force
per contact, and its run-out was 2.3% longer, ten times the seed spread (N = 1e4,
docs/accuracy.md "A deposited packing"); a fall of a fifth of its height brings H, the
solid fraction, the coordination and the force distribution back to the poured column's,
and the run-out to within 1% of it.

Order: the spheres are deposited in the order of their radii as sampled (the PSD's i.i.d.
random order), not largest first: largest first would layer a polydisperse column by
size (coarse at the bottom), unlike a poured column, whose fill (engine.fill) mixes sizes
over its height before they fall together. A cell grid (cells of the largest diameter)
and a height map per column of cells keep each deposition O(1): O(N) in all. Everything
comes from one seeded numpy Generator: same seed, same packing. The output is in Morton
order with the radii reordered, as engine.fill.fill_box's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .fill import in_morton_order

#: a column's deposited heights are stretched by this before it settles (module docstring)
COLUMN_STRETCH = 1.2
#: solid fraction assumed when sizing the grid (below any deposited packing's, so it rarely grows)
GRID_SOLID_FRACTION = 0.40
#: the sphere rests once no downward step this small (times its radius) lowers it
REST_STEP_RATIO = 1e-3
#: largest descent steps per sphere (a sphere that reaches it stays where it is: still overlap-free)
MAX_STEPS = 2000
#: an overlap is pushed out to this many gaps (accepted from one gap: the slack lets the sweeps agree)
PUSH = 1.5
#: contacts within this many gaps constrain the roll's direction
ACTIVE = 2.5
#: at most this many of them are kept
MAX_CONTACTS = 12
#: projection sweeps per trial step
SWEEPS = 8


@njit(cache=True, inline="always")
def _cell(x, y, z, lo, floor, h, nx, ny, nz):
    """The grid cell holding (x, y, z), clamped to the grid."""
    return (min(nx - 1, max(0, int((x - lo[0]) / h))), min(ny - 1, max(0, int((y - lo[1]) / h))),
            min(nz - 1, max(0, int((z - floor) / h))))


@njit(cache=True, inline="always")
def _inside(x, y, z, r, lo, hi, floor, disc, gap):
    """The walls' projection: inside the box's x, y ranges (and the vertical tube), above the floor."""
    x = min(max(x, lo[0] + r), hi[0] - r)
    y = min(max(y, lo[1] + r), hi[1] - r)
    if disc[3] > 0.0:
        dx, dy = x - disc[1], y - disc[2]
        far = disc[3] - r - gap
        rho = math.sqrt(dx * dx + dy * dy)
        if rho > far:
            x, y = disc[1] + dx * far / rho, disc[2] + dy * far / rho
    return x, y, max(z, floor + r)


@njit(cache=True)
def _contact_normals(x, y, z, r, lo, hi, floor, disc, gap, pos, radii, head, nxt, nx, ny, nz, h, normals):
    """Unit normals (out of each obstacle) of the walls and fixed spheres within ACTIVE gaps: the
    contacts that constrain the roll. Returns their count (at most MAX_CONTACTS, nearest kept last)."""
    k = 0
    reach = ACTIVE * gap
    for side, nxw, nyw in ((x - lo[0] - r, 1.0, 0.0), (hi[0] - x - r, -1.0, 0.0),
                           (y - lo[1] - r, 0.0, 1.0), (hi[1] - y - r, 0.0, -1.0)):
        if side < reach and k < MAX_CONTACTS:
            normals[k, 0], normals[k, 1], normals[k, 2] = nxw, nyw, 0.0
            k += 1
    if z - floor - r < reach and k < MAX_CONTACTS:
        normals[k, 0], normals[k, 1], normals[k, 2] = 0.0, 0.0, 1.0
        k += 1
    if disc[3] > 0.0:
        ex, ey = x - disc[1], y - disc[2]
        rho = math.sqrt(ex * ex + ey * ey)
        if disc[3] - r - gap - rho < reach and rho > 0.0 and k < MAX_CONTACTS:
            normals[k, 0], normals[k, 1], normals[k, 2] = -ex / rho, -ey / rho, 0.0
            k += 1
    kx, ky, kz = _cell(x, y, z, lo, floor, h, nx, ny, nz)
    for ox in range(max(0, kx - 1), min(nx, kx + 2)):
        for oy in range(max(0, ky - 1), min(ny, ky + 2)):
            for oz in range(max(0, kz - 1), min(nz, kz + 2)):
                j = head[(ox * ny + oy) * nz + oz]
                while j >= 0:
                    ex, ey, ez = x - pos[j, 0], y - pos[j, 1], z - pos[j, 2]
                    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                    if dist < r + radii[j] + reach and dist > 0.0 and k < MAX_CONTACTS:
                        normals[k, 0], normals[k, 1], normals[k, 2] = ex / dist, ey / dist, ez / dist
                        k += 1
                    j = nxt[j]
    return k


@njit(cache=True)
def _roll_direction(normals, k):
    """Gravity's component that the contacts let through: d = g + sum(l_j n_j), l_j >= 0, |d| least
    (a non-negative least squares, by the active sets of up to three contacts). d = 0: the sphere
    is held (the upward vertical is in the cone of its contact normals: a stable rest)."""
    for a in range(k):  # held by three (or fewer, below) contacts?
        for b in range(a + 1, k):
            for c in range(b + 1, k):
                m00, m01, m02 = normals[a, 0], normals[b, 0], normals[c, 0]
                m10, m11, m12 = normals[a, 1], normals[b, 1], normals[c, 1]
                m20, m21, m22 = normals[a, 2], normals[b, 2], normals[c, 2]
                det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
                       + m02 * (m10 * m21 - m11 * m20))
                if abs(det) < 1e-9:
                    continue
                la = (m01 * m12 - m02 * m11) / det  # Cramer's rule for N l = e_z
                lb = (m02 * m10 - m00 * m12) / det
                lc = (m00 * m11 - m01 * m10) / det
                if la >= 0.0 and lb >= 0.0 and lc >= 0.0:
                    return 0.0, 0.0, 0.0
    best, bx, by, bz = 2.0, 0.0, 0.0, 0.0
    for a in range(-1, k):  # no contact (a = -1), one (b = -1) or two active
        for b in range(-1, k):
            if b != -1 and b <= a:
                continue
            if a == -1 and b != -1:
                continue
            dx, dy, dz = 0.0, 0.0, -1.0
            if a >= 0 and b == -1:
                la = normals[a, 2]
                if la <= 0.0:
                    continue
                dx, dy, dz = la * normals[a, 0], la * normals[a, 1], la * normals[a, 2] - 1.0
            elif a >= 0:
                c = normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1] + normals[a, 2] * normals[b, 2]
                det = 1.0 - c * c
                if det < 1e-12:
                    continue
                la = (normals[a, 2] - c * normals[b, 2]) / det
                lb = (normals[b, 2] - c * normals[a, 2]) / det
                if la <= 0.0 or lb <= 0.0:
                    continue
                dx = la * normals[a, 0] + lb * normals[b, 0]
                dy = la * normals[a, 1] + lb * normals[b, 1]
                dz = la * normals[a, 2] + lb * normals[b, 2] - 1.0
            ok = True
            for m in range(k):  # moving along d must not close any contact
                if normals[m, 0] * dx + normals[m, 1] * dy + normals[m, 2] * dz < -1e-9:
                    ok = False
                    break
            size = dx * dx + dy * dy + dz * dz
            if ok and size < best:
                best, bx, by, bz = size, dx, dy, dz
    if best > 1.5:  # no admissible direction (contacts in conflict): held
        return 0.0, 0.0, 0.0
    return bx, by, bz


@njit(cache=True)
def _deposit(radii, lo, hi, floor, gap, uniforms, disc, nz, bed):
    """The first len(bed) spheres are a fixed bed at the places `bed` gives; the others are
    deposited onto it (and the floor) one at a time."""
    n = radii.shape[0]
    r_max = radii.max() if n else 0.0
    h = 2.0 * r_max + PUSH * gap
    nx = max(1, int((hi[0] - lo[0]) / h) + 1)
    ny = max(1, int((hi[1] - lo[1]) / h) + 1)
    head = np.full(nx * ny * nz, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    top = np.full(nx * ny, floor, dtype=np.float64)  # highest sphere top per column of cells
    pos = np.zeros((n, 3))
    normals = np.zeros((MAX_CONTACTS, 3))
    u = 0
    n_u = uniforms.shape[0]
    n_bed = bed.shape[0]
    for i in range(n_bed):
        if not _insert(i, bed[i, 0], bed[i, 1], bed[i, 2], radii[i], pos, head, nxt, top, lo, floor, h, nx, ny, nz):
            return pos, False
    for i in range(n_bed, n):
        r = radii[i]
        while True:  # a uniformly random (x, y) in the footprint (and the tube)
            x = lo[0] + r + (hi[0] - lo[0] - 2 * r) * uniforms[u % n_u, 0]
            y = lo[1] + r + (hi[1] - lo[1] - 2 * r) * uniforms[u % n_u, 1]
            u += 1
            if disc[3] <= 0.0 or (x - disc[1]) ** 2 + (y - disc[2]) ** 2 <= (disc[3] - r - gap) ** 2:
                break
        cx = min(nx - 1, int((x - lo[0]) / h))
        cy = min(ny - 1, int((y - lo[1]) / h))
        # the vertical fall: the highest contact among the spheres of the 3 x 3 columns around it
        z = floor + r
        surface = floor
        for ox in range(max(0, cx - 1), min(nx, cx + 2)):
            for oy in range(max(0, cy - 1), min(ny, cy + 2)):
                surface = max(surface, top[ox * ny + oy])
        cz = min(nz - 1, int((surface - floor) / h) + 1)
        while cz >= 0 and z <= floor + (cz + 1) * h + r + r_max + PUSH * gap:
            for ox in range(max(0, cx - 1), min(nx, cx + 2)):
                for oy in range(max(0, cy - 1), min(ny, cy + 2)):
                    j = head[(ox * ny + oy) * nz + cz]
                    while j >= 0:
                        d = r + radii[j] + PUSH * gap
                        q = d * d - (pos[j, 0] - x) ** 2 - (pos[j, 1] - y) ** 2
                        if q > 0.0:
                            z = max(z, pos[j, 2] + math.sqrt(q))
                        j = nxt[j]
            cz -= 1
        # the roll: along gravity projected onto the contacts' tangent cone, then out of any new overlap
        step = 0.5 * r
        direction = True  # the direction is due (at the start and after each step taken)
        dx = dy = dz = 0.0
        for _ in range(MAX_STEPS):
            if direction:
                k = _contact_normals(x, y, z, r, lo, hi, floor, disc, gap, pos, radii, head, nxt,
                                     nx, ny, nz, h, normals)
                dx, dy, dz = _roll_direction(normals, k)
                direction = False
            if dx * dx + dy * dy + dz * dz < 1e-24 or step < REST_STEP_RATIO * r:
                break  # held: gravity is in the cone of its contact normals (or no step lowers it)
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            tx, ty, tz = x + step * dx / norm, y + step * dy / norm, z + step * dz / norm
            clear = False
            for _sweep in range(SWEEPS):
                tx, ty, tz = _inside(tx, ty, tz, r, lo, hi, floor, disc, gap)
                clear = True
                kx, ky, kz = _cell(tx, ty, tz, lo, floor, h, nx, ny, nz)
                for ox in range(max(0, kx - 1), min(nx, kx + 2)):
                    for oy in range(max(0, ky - 1), min(ny, ky + 2)):
                        for oz in range(max(0, kz - 1), min(nz, kz + 2)):
                            j = head[(ox * ny + oy) * nz + oz]
                            while j >= 0:
                                ex, ey, ez = tx - pos[j, 0], ty - pos[j, 1], tz - pos[j, 2]
                                dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                                if dist < r + radii[j] + gap:
                                    clear = False
                                    if dist == 0.0:
                                        ex, ey, ez, dist = 0.0, 0.0, 1.0, 1.0
                                    push = (r + radii[j] + PUSH * gap) / dist
                                    tx = pos[j, 0] + ex * push
                                    ty = pos[j, 1] + ey * push
                                    tz = pos[j, 2] + ez * push
                                j = nxt[j]
                if clear:  # nothing pushed it after the walls' projection: inside and clear
                    break
            if clear and tz < z - 1e-12 * r:
                x, y, z = tx, ty, tz
                step = min(1.5 * step, 0.5 * r)
                direction = True
            else:
                step *= 0.5
        if not _insert(i, x, y, z, r, pos, head, nxt, top, lo, floor, h, nx, ny, nz):
            return pos, False  # the grid is full: the caller retries with a taller one
    return pos, True


@njit(cache=True, inline="always")
def _insert(i, x, y, z, r, pos, head, nxt, top, lo, floor, h, nx, ny, nz):
    """Sphere i at (x, y, z) into the grid and the height map; False if above the grid."""
    cz = max(0, int((z - floor) / h))
    if cz >= nz:
        return False
    pos[i, 0], pos[i, 1], pos[i, 2] = x, y, z
    cx = min(nx - 1, max(0, int((x - lo[0]) / h)))
    cy = min(ny - 1, max(0, int((y - lo[1]) / h)))
    k = (cx * ny + cy) * nz + cz
    nxt[i] = head[k]
    head[k] = i
    top[cx * ny + cy] = max(top[cx * ny + cy], z + r)
    return True


def deposit_box(
    radius_m: np.ndarray,
    x_range_m: tuple[float, float],
    y_range_m: tuple[float, float],
    rng: np.random.Generator,
    *,
    gap_m: float | None = None,
    floor_m: float = 0.0,
    disc: tuple[int, float, float, float] | None = None,
    stretch: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of spheres deposited at rest in x, y ranges on the floor z = floor_m.

    The contract of engine.fill.fill_box: (position_m (N,3), radius_m (N,)) in Morton
    order, radii reordered with their particles, no two spheres closer than gap_m
    (default 0.1% of the smallest radius: a deposited packing is nearly in contact, so
    it has only its elastic compression left to settle). disc (1, centre_x, centre_y,
    radius): also inside that vertical tube; a horizontal circle (axis 2, a drum) is
    refused (ValueError), as the fall from above does not start inside it. stretch > 1
    multiplies every height above the floor after the deposition (COLUMN_STRETCH).
    """
    radii = np.ascontiguousarray(radius_m, dtype=np.float64)
    n = len(radii)
    if disc is not None and disc[0] != 1:
        raise ValueError("deposition supports a vertical tube (disc axis 1) only")
    gap = 1e-3 * radii.min() if gap_m is None else gap_m
    lo = np.array([x_range_m[0], y_range_m[0]])
    hi = np.array([x_range_m[1], y_range_m[1]])
    circle = np.array([float(disc[0]), disc[1], disc[2], disc[3]] if disc is not None else [0.0, 0.0, 0.0, 0.0])
    area = math.pi * disc[3] ** 2 if disc is not None else (hi[0] - lo[0]) * (hi[1] - lo[1])
    h = 2.0 * radii.max() + PUSH * gap if n else 1.0
    nz = _grid_layers(radii, area, h)
    pos = _deposit_grown(radii, lo, hi, floor_m, gap, rng.random((4 * n + 1024, 2)), circle, nz, np.zeros((0, 3)))
    pos[:, 2] = floor_m + stretch * (pos[:, 2] - floor_m)  # only heights grow: no gap closes
    return in_morton_order(pos, radii, np.array([lo[0], lo[1], floor_m]))


def _grid_layers(radii: np.ndarray, area_m2: float, h: float, above_m: float = 0.0) -> int:
    """Layers of the deposition grid (cells h high): the spheres' volume at GRID_SOLID_FRACTION
    over the footprint, on top of a bed reaching above_m, and four spare."""
    volume = float(np.sum(4.0 / 3.0 * math.pi * radii**3))
    return int((above_m + volume / (GRID_SOLID_FRACTION * area_m2)) / h) + 4


def _deposit_grown(radii, lo, hi, floor, gap, uniforms, circle, nz, bed) -> np.ndarray:
    """_deposit on a grid of nz layers, grown by half until everything fits."""
    while True:
        pos, ok = _deposit(radii, lo, hi, floor, gap, uniforms, circle, nz, bed)
        if ok:
            return pos
        nz = int(1.5 * nz) + 1


def deposit_onto(bed_position_m: np.ndarray, bed_radius_m: np.ndarray, radius_m: np.ndarray,
                 x_range_m: tuple[float, float], y_range_m: tuple[float, float], rng: np.random.Generator,
                 *, gap_m: float | None = None, floor_m: float = 0.0) -> np.ndarray:
    """Places for spheres of `radius_m` deposited (drop and roll, as deposit_box) onto a
    fixed bed of spheres in the box: (len(radius_m), 3), in the given order, each held on
    the bed, the floor or the walls with a gap of gap_m (default 0.1% of the smallest
    radius) from everything, the bed included. Why: grains a settling column has thrown
    into the air can be put back at rest on its surface (benchmarks/settling_phases.py)
    instead of being stepped through their flight and bounces."""
    bed = np.ascontiguousarray(bed_position_m, dtype=np.float64).reshape(-1, 3)
    radii = np.concatenate([np.asarray(bed_radius_m, dtype=np.float64), np.asarray(radius_m, dtype=np.float64)])
    new = len(radii) - len(bed)
    gap = 1e-3 * float(np.min(radius_m)) if gap_m is None else gap_m
    lo = np.array([x_range_m[0], y_range_m[0]])
    hi = np.array([x_range_m[1], y_range_m[1]])
    h = 2.0 * radii.max() + PUSH * gap
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    nz = _grid_layers(radii[len(bed):], area, h, float(bed[:, 2].max() - floor_m) if len(bed) else 0.0)
    pos = _deposit_grown(radii, lo, hi, floor_m, gap, rng.random((4 * new + 1024, 2)), np.zeros(4), nz, bed)
    return pos[len(bed):].copy()
