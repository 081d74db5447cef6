"""Triangle-mesh walls: closest-feature sphere-triangle contact, each particle's candidate
triangles (a cell-binned broad phase, rebuilt with the pair list), rigid wall motion, and
the load on each mesh. Compiled only in a variant with MESH (a scene without meshes has
none of this code).

The mesh arrays travel as one tuple (engine.mesh.MeshState.arrays):
  tri_ref (T, 9) the vertices a, b, c at the reference placement; tri (T, 9) where they
  are now; tri_mesh (T,) the mesh of each triangle; motion (M, 11) each mesh's rigid
  motion, velocity v (3), angular velocity w (3) about the centre c (3), on between
  t_on and t_off; clock [now, time of the last list build, any mesh moves, largest wall
  speed bound]; ml_start (N + 1,), ml_t the candidate triangles of each particle;
  mhist (N, MESH_SLOTS, MESH_ROW) each particle's mesh contacts: the overlap (> 0: on),
  the normal, the mesh and the springs; load (blocks, M, 6) the impulse of force and torque (about c) on each mesh;
  mlaw (M, K) each mesh's law constants (engine.contact's, the scene's wall law unless the mesh has its own).

One contact per touching feature, not per touching triangle: the triangles touching a
sphere are taken nearest first, and one is dropped when its closest point lies on a
nearer touching triangle (a grain above the shared edge of two faces, or beside it, would
otherwise be pushed twice; Ericson 2005, Real-Time Collision Detection 5.1.5 for the
closest point; the rule as in Kremmer & Favier 2001 and LIGGGHTS' mesh walls). A
contact's springs follow its normal, not its triangle: each contact takes the slot of
last step's contact with the same mesh whose normal is nearest (within MESH_MATCH_COS), so sliding or
rolling from one triangle to the next keeps the history, turned into the new tangent
plane; two contacts at a concave kink (floor and wall) keep two slots.
"""

import math

import numpy as np
from numba import njit

from .diagnostics import spring_energy
from .flags import *  # noqa: F401,F403
from .contact import contact_terms, cross


@njit(inline="always", cache=True)
def closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """The point of triangle abc nearest to p (Ericson 2005, 5.1.5: the Voronoi regions of
    the vertices, then the edges, then the face), and 1.0 when it is inside the face (0.0 on
    an edge or a vertex)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 0.0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 0.0
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 0.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 0.0
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 0.0
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 1.0


@njit(inline="always", cache=True)
def distance_sq_to_triangle(tri, t, px, py, pz):
    """|p - q|^2 and q, q the point of triangle t nearest to p, and whether q is inside the face."""
    qx, qy, qz, face = closest_on_triangle(px, py, pz, tri[t, 0], tri[t, 1], tri[t, 2], tri[t, 3], tri[t, 4],
                                     tri[t, 5], tri[t, 6], tri[t, 7], tri[t, 8])
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2, qx, qy, qz, face


@njit(cache=True)
def place_meshes(tri_ref, tri, tri_mesh, motion, time):
    """tri at `time`: each vertex x = c + d + R(theta)(x_ref - c), d = v s and theta = |w| s
    about w/|w| (Rodrigues' formula), s the time the motion has been on (clamped to
    [t_on, t_off])."""
    for t in range(tri_ref.shape[0]):
        m = tri_mesh[t]
        s = min(max(time, motion[m, 9]), motion[m, 10]) - motion[m, 9]
        wx, wy, wz = motion[m, 3], motion[m, 4], motion[m, 5]
        w = math.sqrt(wx * wx + wy * wy + wz * wz)
        theta = w * s
        ux, uy, uz = (wx / w, wy / w, wz / w) if w > 0.0 else (0.0, 0.0, 1.0)
        cs, sn = math.cos(theta), math.sin(theta)
        for v in range(3):
            rx = tri_ref[t, 3 * v] - motion[m, 6]
            ry = tri_ref[t, 3 * v + 1] - motion[m, 7]
            rz = tri_ref[t, 3 * v + 2] - motion[m, 8]
            kx, ky, kz = cross(ux, uy, uz, rx, ry, rz)
            kd = (ux * rx + uy * ry + uz * rz) * (1.0 - cs)
            tri[t, 3 * v] = motion[m, 6] + motion[m, 0] * s + rx * cs + kx * sn + ux * kd
            tri[t, 3 * v + 1] = motion[m, 7] + motion[m, 1] * s + ry * cs + ky * sn + uy * kd
            tri[t, 3 * v + 2] = motion[m, 8] + motion[m, 2] * s + rz * cs + kz * sn + uz * kd


@njit(inline="always", cache=True)
def mesh_velocity(motion, m, time, px, py, pz):
    """The wall's velocity at p (v + w x (p - c(t))) and its angular velocity; zero outside
    [t_on, t_off]."""
    if time < motion[m, 9] or time > motion[m, 10]:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    s = time - motion[m, 9]
    rx = px - (motion[m, 6] + motion[m, 0] * s)
    ry = py - (motion[m, 7] + motion[m, 1] * s)
    rz = pz - (motion[m, 8] + motion[m, 2] * s)
    wx, wy, wz = motion[m, 3], motion[m, 4], motion[m, 5]
    ex, ey, ez = cross(wx, wy, wz, rx, ry, rz)
    return motion[m, 0] + ex, motion[m, 1] + ey, motion[m, 2] + ez, wx, wy, wz


@njit(cache=True)
def build_mesh_list(pos, rad, margin, tri, ml_start, ml_t):
    """Each particle's triangles nearer than its radius + margin, as build_wall_list's
    walls (margin = skin; advance rebuilds before a particle or a wall moves half of it).
    The triangles are binned by their bounding boxes into cells at least a reach wide, so
    a particle tests the triangles of the cells its reach overlaps (at most 2 x 2 x 2),
    whatever the mesh's size. Returns the count, or -1 when ml_t is too short."""
    n = pos.shape[0]
    nt = tri.shape[0]
    if n == 0 or nt == 0:
        ml_start[:] = 0
        return 0
    reach = 0.0
    lo = np.empty(3)
    hi = np.empty(3)
    for c in range(3):
        lo[c] = np.inf
        hi[c] = -np.inf
    for i in range(n):
        reach = max(reach, rad[i] + margin)
        for c in range(3):
            lo[c] = min(lo[c], pos[i, c])
            hi[c] = max(hi[c], pos[i, c])
    for c in range(3):
        lo[c] -= reach
        hi[c] += reach
    # cells a reach wide, but no more cells than particles and triangles together
    cell = reach
    volume = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2])
    budget = 4.0 * (n + nt) + 64.0
    if volume / cell**3 > budget:
        cell = (volume / budget) ** (1.0 / 3.0)
    dims = np.empty(3, dtype=np.int64)
    for c in range(3):
        dims[c] = max(1, int((hi[c] - lo[c]) / cell) + 1)
    ncell = dims[0] * dims[1] * dims[2]
    cell_start = np.zeros(ncell + 1, dtype=np.int64)
    box = np.empty((nt, 6), dtype=np.int64)  # each triangle's cell range, clipped
    for t in range(nt):
        inside = True
        for c in range(3):
            a = min(tri[t, c], tri[t, 3 + c], tri[t, 6 + c])
            b = max(tri[t, c], tri[t, 3 + c], tri[t, 6 + c])
            if b < lo[c] or a > hi[c]:
                inside = False
            box[t, c] = min(dims[c] - 1, max(0, int((a - lo[c]) / cell)))
            box[t, 3 + c] = min(dims[c] - 1, max(0, int((b - lo[c]) / cell)))
        if not inside:
            box[t, 3] = -1  # no cell
        for x in range(box[t, 0], box[t, 3] + 1):
            for y in range(box[t, 1], box[t, 4] + 1):
                for z in range(box[t, 2], box[t, 5] + 1):
                    cell_start[(x * dims[1] + y) * dims[2] + z + 1] += 1
    for k in range(ncell):
        cell_start[k + 1] += cell_start[k]
    fill = cell_start[:-1].copy()
    cell_t = np.empty(cell_start[ncell], dtype=np.int64)
    for t in range(nt):
        for x in range(box[t, 0], box[t, 3] + 1):
            for y in range(box[t, 1], box[t, 4] + 1):
                for z in range(box[t, 2], box[t, 5] + 1):
                    k = (x * dims[1] + y) * dims[2] + z
                    cell_t[fill[k]] = t
                    fill[k] += 1
    seen = np.full(nt, -1, dtype=np.int64)
    m = 0
    cap = ml_t.shape[0]
    c0 = np.empty(3, dtype=np.int64)
    c1 = np.empty(3, dtype=np.int64)
    for i in range(n):
        ml_start[i] = m
        r = rad[i] + margin
        r2 = r * r
        for c in range(3):
            c0[c] = min(dims[c] - 1, max(0, int((pos[i, c] - r - lo[c]) / cell)))
            c1[c] = min(dims[c] - 1, max(0, int((pos[i, c] + r - lo[c]) / cell)))
        for x in range(c0[0], c1[0] + 1):
            for y in range(c0[1], c1[1] + 1):
                for z in range(c0[2], c1[2] + 1):
                    k = (x * dims[1] + y) * dims[2] + z
                    for q in range(cell_start[k], cell_start[k + 1]):
                        t = cell_t[q]
                        if seen[t] == i:
                            continue
                        seen[t] = i
                        d2, _, _, _, _ = distance_sq_to_triangle(tri, t, pos[i, 0], pos[i, 1], pos[i, 2])
                        if not (d2 >= r2):  # NaN: listed, the guards see it
                            if m >= cap:
                                return -1
                            ml_t[m] = t
                            m += 1
        # a particle's triangles in index order, so that its contacts do not depend on the
        # binning (insertion sort: a handful each)
        for a in range(ml_start[i] + 1, m):
            v = ml_t[a]
            b = a - 1
            while b >= ml_start[i] and ml_t[b] > v:
                ml_t[b + 1] = ml_t[b]
                b -= 1
            ml_t[b + 1] = v
    ml_start[n] = m
    return m


@njit(inline="always", cache=True)
def touching_features(i, pos, rad, tri, ml_start, ml_t, cand_t, cand_d, cand_p):
    """Particle i's touching triangles, nearest first, in cand_t (their squared distance
    in cand_d, closest point in cand_p); a triangle whose closest point lies on a nearer
    touching one, taken or not, is marked -1 - t: the same feature, one contact (a point
    inside a face lies on no other triangle of a mesh that does not cut itself, so only
    edge and vertex points are tested). Returns their count."""
    ri = rad[i]
    xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
    nc = 0
    for q in range(ml_start[i], ml_start[i + 1]):
        t = ml_t[q]
        d2, qx, qy, qz, face = distance_sq_to_triangle(tri, t, xi, yi, zi)
        if d2 < ri * ri and nc < MESH_CANDIDATES:
            k = nc  # insertion by distance; ties keep index order
            while k > 0 and cand_d[k - 1] > d2:
                cand_t[k] = cand_t[k - 1]
                cand_d[k] = cand_d[k - 1]
                cand_p[k, 0], cand_p[k, 1], cand_p[k, 2] = cand_p[k - 1, 0], cand_p[k - 1, 1], cand_p[k - 1, 2]
                cand_p[k, 3] = cand_p[k - 1, 3]
                k -= 1
            cand_t[k] = t
            cand_d[k] = d2
            cand_p[k, 0], cand_p[k, 1], cand_p[k, 2], cand_p[k, 3] = qx, qy, qz, face
            nc += 1
    tol2 = (1e-9 * ri) ** 2
    for a in range(1, nc):
        if cand_p[a, 3] > 0.0:
            continue
        for b in range(a):
            t = cand_t[b] if cand_t[b] >= 0 else -1 - cand_t[b]
            e2, _, _, _, _ = distance_sq_to_triangle(tri, t, cand_p[a, 0], cand_p[a, 1], cand_p[a, 2])
            if e2 <= tol2:
                cand_t[a] = -1 - cand_t[a]
                break
    return nc


@njit(cache=True)
def mesh_forces(i0, i1, pos, vel, omg, rad, mass, frc, trq, mesh, dt, max_ratio):
    """Each particle in [i0, i1) against its listed triangles: its touching features, one
    contact each (the module's rule), their terms from contact_terms as a plane wall's
    (R_eff = r, m_eff = m, d_eff = 2r), the wall's velocity at the contact point, and the
    springs carried in the slot whose normal is nearest."""
    tri_ref, tri, tri_mesh, motion, clock, ml_start, ml_t, mhist, load, mlaw = mesh
    time = clock[0]
    cand_t = np.empty(MESH_CANDIDATES, dtype=np.int64)
    cand_d = np.empty(MESH_CANDIDATES)
    cand_p = np.empty((MESH_CANDIDATES, 4))
    was_on = np.zeros(MESH_SLOTS, dtype=np.uint8)  # the slot held a contact at the last evaluation
    taken = np.zeros(MESH_SLOTS, dtype=np.uint8)  # ... and holds one of this evaluation's
    for i in range(i0, i1):
        ri = rad[i]
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        nc = 0
        if ml_start[i + 1] > ml_start[i]:  # most grains of a bed are far from every wall
            nc = touching_features(i, pos, rad, tri, ml_start, ml_t, cand_t, cand_d, cand_p)
        if HISTORY:  # the rows stay in place: a contact updates its own, an ended one is cleared
            on = False
            for s in range(MESH_SLOTS):
                was_on[s] = mhist[i, s, 0] > 0.0
                on = on or was_on[s] != 0
                taken[s] = 0
            if nc == 0:
                if on:  # its contacts have ended
                    for s in range(MESH_SLOTS):
                        for c in range(MESH_ROW):
                            mhist[i, s, c] = 0.0
                continue
        for a in range(nc):
            if cand_t[a] < 0:  # the feature of a nearer triangle's contact
                continue
            px, py, pz = cand_p[a, 0], cand_p[a, 1], cand_p[a, 2]
            t = cand_t[a]
            m = tri_mesh[t]
            dist = math.sqrt(cand_d[a])
            if dist > 0.0:
                nx, ny, nz = (xi - px) / dist, (yi - py) / dist, (zi - pz) / dist
            else:  # the centre on the triangle: push along the face normal
                ux, uy, uz = cross(tri[t, 3] - tri[t, 0], tri[t, 4] - tri[t, 1], tri[t, 5] - tri[t, 2],
                                   tri[t, 6] - tri[t, 0], tri[t, 7] - tri[t, 1], tri[t, 8] - tri[t, 2])
                un = math.sqrt(ux * ux + uy * uy + uz * uz)
                nx, ny, nz = ux / un, uy / un, uz / un
            delta = ri - dist
            ratio = delta / ri
            if ratio > max_ratio:
                max_ratio = ratio
            arm = ri - 0.5 * delta
            cpx, cpy, cpz = xi - arm * nx, yi - arm * ny, zi - arm * nz
            vwx, vwy, vwz, wwx, wwy, wwz = mesh_velocity(motion, m, time, cpx, cpy, cpz)
            wx, wy, wz = cross(omg[i, 0], omg[i, 1], omg[i, 2], nx, ny, nz)
            vrx = vel[i, 0] - arm * wx - vwx
            vry = vel[i, 1] - arm * wy - vwy
            vrz = vel[i, 2] - arm * wz - vwz
            stx, sty, stz = 0.0, 0.0, 0.0
            srx, sry, srz = 0.0, 0.0, 0.0
            sox, soy, soz = 0.0, 0.0, 0.0
            slot = -1
            if HISTORY:
                best = MESH_MATCH_COS
                for s in range(MESH_SLOTS):
                    if was_on[s] and taken[s] == 0 and mhist[i, s, 4] == m:
                        dot = mhist[i, s, 1] * nx + mhist[i, s, 2] * ny + mhist[i, s, 3] * nz
                        if dot > best:
                            best = dot
                            slot = s
                if slot >= 0:
                    taken[slot] = 1
                    k = MESH_SPRINGS
                    if SLIDING:
                        stx, sty, stz = turn_spring(mhist[i, slot, k + T0], mhist[i, slot, k + 1 + T0], mhist[i, slot, k + 2 + T0],
                                                    nx, ny, nz)
                    if ROLLING:
                        srx, sry, srz = turn_spring(mhist[i, slot, k + R0], mhist[i, slot, k + 1 + R0], mhist[i, slot, k + 2 + R0],
                                                    nx, ny, nz)
                    if TORSION:
                        s_o = (mhist[i, slot, k + O0] * mhist[i, slot, 1] + mhist[i, slot, k + 1 + O0] * mhist[i, slot, 2]
                               + mhist[i, slot, k + 2 + O0] * mhist[i, slot, 3])
                        sox, soy, soz = s_o * nx, s_o * ny, s_o * nz
            (fx, fy, fz, ctx, cty, ctz, rtx, rty, rtz, otx, oty, otz,
             stx, sty, stz, srx, sry, srz, sox, soy, soz) = contact_terms(
                mlaw[m], delta, ri, mass[i], 2.0 * ri, nx, ny, nz, vrx, vry, vrz,
                omg[i, 0] - wwx, omg[i, 1] - wwy, omg[i, 2] - wwz,
                stx, sty, stz, srx, sry, srz, sox, soy, soz, dt)
            tx, ty, tz = 0.0, 0.0, 0.0
            if SLIDING:
                tx -= arm * ctx
                ty -= arm * cty
                tz -= arm * ctz
            if ROLLING:
                tx += rtx
                ty += rty
                tz += rtz
            if ROLLING_TORQUE:
                tx += arm * rtx
                ty += arm * rty
                tz += arm * rtz
            if TORSION:
                tx += otx
                ty += oty
                tz += otz
            if HISTORY:
                # the contact's row: the matched slot, else the first free one
                if slot < 0:
                    slot = free_slot(was_on, taken)
                if slot >= 0:  # more contacts than slots: the rest go without history
                    mhist[i, slot, 0] = delta  # > 0: the slot is on
                    mhist[i, slot, 1] = nx
                    mhist[i, slot, 2] = ny
                    mhist[i, slot, 3] = nz
                    mhist[i, slot, 4] = m
                    if SLIDING:
                        mhist[i, slot, MESH_SPRINGS + T0] = stx
                        mhist[i, slot, MESH_SPRINGS + 1 + T0] = sty
                        mhist[i, slot, MESH_SPRINGS + 2 + T0] = stz
                    if ROLLING:
                        mhist[i, slot, MESH_SPRINGS + R0] = srx
                        mhist[i, slot, MESH_SPRINGS + 1 + R0] = sry
                        mhist[i, slot, MESH_SPRINGS + 2 + R0] = srz
                    if TORSION:
                        mhist[i, slot, MESH_SPRINGS + O0] = sox
                        mhist[i, slot, MESH_SPRINGS + 1 + O0] = soy
                        mhist[i, slot, MESH_SPRINGS + 2 + O0] = soz
            frc[i, 0] += fx
            frc[i, 1] += fy
            frc[i, 2] += fz
            trq[i, 0] += tx
            trq[i, 1] += ty
            trq[i, 2] += tz
            # the wall's share, as impulse: -F, and -(r x F + tau) about the mesh's centre
            # (the particle's angular momentum about c changes by r x F + tau)
            s_on = min(max(time, motion[m, 9]), motion[m, 10]) - motion[m, 9]
            rx = xi - (motion[m, 6] + motion[m, 0] * s_on)
            ry = yi - (motion[m, 7] + motion[m, 1] * s_on)
            rz = zi - (motion[m, 8] + motion[m, 2] * s_on)
            mx, my, mz = cross(rx, ry, rz, fx, fy, fz)
            blk = i // BLOCK
            load[blk, m, 0] -= fx * dt
            load[blk, m, 1] -= fy * dt
            load[blk, m, 2] -= fz * dt
            load[blk, m, 3] -= (mx + tx) * dt
            load[blk, m, 4] -= (my + ty) * dt
            load[blk, m, 5] -= (mz + tz) * dt
        if HISTORY:
            for s in range(MESH_SLOTS):
                if was_on[s] and taken[s] == 0:  # a contact that has ended
                    for c in range(MESH_ROW):
                        mhist[i, s, c] = 0.0
    return max_ratio


@njit(inline="always", cache=True)
def free_slot(was_on, taken):
    """A slot for a contact that matched none of last step's: one that was free last step
    (a later contact may still match an old one), else any not taken; -1 when none is
    left (the contact goes without history). Takes it."""
    for s in range(MESH_SLOTS):
        if taken[s] == 0 and was_on[s] == 0:
            taken[s] = 1
            return s
    for s in range(MESH_SLOTS):
        if taken[s] == 0:
            taken[s] = 1
            return s
    return -1


@njit(inline="always", cache=True)
def turn_spring(sx, sy, sz, nx, ny, nz):
    """A tangential spring carried to a contact whose normal has turned: projected onto the
    new tangent plane and scaled back to its length (a rotation, to first order)."""
    s2 = sx * sx + sy * sy + sz * sz
    d = sx * nx + sy * ny + sz * nz
    tx, ty, tz = sx - d * nx, sy - d * ny, sz - d * nz
    t2 = tx * tx + ty * ty + tz * tz
    if t2 <= 0.0:
        return 0.0, 0.0, 0.0
    scale = math.sqrt(s2 / t2)
    return tx * scale, ty * scale, tz * scale


@njit(cache=True)
def mesh_max_overlap_ratio(pos, rad, tri, ml_start, ml_t, worst):
    """The largest overlap ratio with any listed triangle (diagnostics, between steps)."""
    for i in range(pos.shape[0]):
        for q in range(ml_start[i], ml_start[i + 1]):
            d2, _, _, _, _ = distance_sq_to_triangle(tri, ml_t[q], pos[i, 0], pos[i, 1], pos[i, 2])
            d = math.sqrt(d2)
            if d < rad[i]:
                worst = max(worst, (rad[i] - d) / rad[i])
    return worst


@njit(cache=True)
def mesh_contact_energy(pos, rad, mass, mesh):
    """Elastic energy of the mesh contacts, J: each touching feature's normal spring, and
    the springs of each slot that is on (at the overlap it holds, the last evaluation's)."""
    tri, tri_mesh = mesh[1], mesh[2]
    ml_start, ml_t, mhist, mlaw = mesh[5], mesh[6], mesh[7], mesh[9]
    cand_t = np.empty(MESH_CANDIDATES, dtype=np.int64)
    cand_d = np.empty(MESH_CANDIDATES)
    cand_p = np.empty((MESH_CANDIDATES, 4))
    e = 0.0
    for i in range(pos.shape[0]):
        nc = touching_features(i, pos, rad, tri, ml_start, ml_t, cand_t, cand_d, cand_p)
        for a in range(nc):
            if cand_t[a] >= 0:
                c = mlaw[tri_mesh[cand_t[a]]]
                e += law.normal_energy(c, rad[i] - math.sqrt(cand_d[a]), rad[i])
        if HISTORY:
            springs = mhist[i, :, MESH_SPRINGS:]
            for s in range(MESH_SLOTS):
                if mhist[i, s, 0] > 0.0:
                    c = mlaw[int(mhist[i, s, 4])]
                    e += spring_energy(c, law.contact_scale(c, mhist[i, s, 0], rad[i]), mass[i], springs, s)
    return e
