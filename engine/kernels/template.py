"""Force and time-step kernels, specialised per scene by compile-time flags.

This file is a template: `engine.kernels.load_variant` writes a copy with the three
flags below replaced by constants and imports it, so numba folds every `if SLIDING:`
away and an absent friction mode costs nothing (shared/reference/numba-performance.md).
Helpers take and return scalars or tuples only (no arrays), which keeps reference
counting out of the pair loop.

Pair forces in chunks of CHUNK listed pairs (pair_forces): the touching pairs are found
in list order, pair_terms computes their force, torques and advanced springs into
columns, reading the particles and the pairs' history rows only, in a loop LLVM
vectorises (padded to whole vector iterations, PAD, so that a pair's bits do not depend
on where in the chunk it falls); add_pair_terms then adds the chunk's terms to the
particles in list order, the order in which the one-pass kernel before it added them.

THREADED compiles the threaded kernel (numba prange over fixed blocks of BLOCK particles,
which the Morton order of the fill makes compact in space): a block computes the terms
of its particles' pairs (i < j) and adds both sides of each, except that the other side
of a pair whose j lies in a later block goes into the pair's slot; a second parallel pass
lets each particle gather those slots in the list's order (inc_start, slot_of: the
block-crossing pairs only, their slots laid out in the order they are gathered; a slot
holds zero unless its pair touched at the last force evaluation). Every sum therefore
has one order, set by the list and the blocks, never by the threads, so a trajectory is
bitwise the same with any thread count.
It differs from the serial kernel's by the order in which the block-crossing pairs are
added only. The serial variant (THREADED False) compiles prange as range and none of the
threaded branches.

Contact conventions: shared/reference/contact-law.md (MercuryDPM). History row layout
per contact: the springs of the modes compiled in, in the order xi_t (3), xi_r (3), xi_o
(3), from columns T0, R0 and O0, HISTORY_WIDTH in all (none in a frictionless scene,
which so stores and copies no spring); pair_terms gathers a pair's row and writes its
advanced springs into a column, which pair_forces copies back into the row. A one-byte
flag per contact says whether it touched at the last force evaluation. Walls keep one
row per particle and wall (whist[i, w]), in the same layout.
"""

import math

import numpy as np
from numba import njit, prange
from numba.core.compiler import Compiler

SLIDING = True  # FLAG
ROLLING = True  # FLAG
TORSION = True  # FLAG
THREADED = False  # FLAG

# a history row's columns: each mode's three spring components from its first column, the
# modes compiled out left out (engine.simulation lays the arrays out from these)
T0 = 0
R0 = T0 + 3 * SLIDING
O0 = R0 + 3 * ROLLING
HISTORY_WIDTH = O0 + 3 * TORSION

# particles per block of the threaded kernel's parallel loops: the partition of every
# parallel sum, fixed so that it does not depend on the thread count. Larger blocks leave
# fewer pairs crossing blocks (Morton-ordered settled box: 28% at 256, 15% at 1024, 6% at
# 4096) but fewer blocks to share among the threads.
BLOCK = 1024

# LLVM may reassociate and contract (fma) in the force loops, but NaN and inf keep their
# meaning, so a blow-up still surfaces as non-finite state for the guards.
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
# touch_flags: IEEE arithmetic in program order, so that the contact test reads the same
# in the vectorised body and in its scalar remainder
EXACT = {"nsz"}
# pair_terms runs FAST, but only in its vectorised body: fma contraction and approximate
# functions make the scalar remainder's bits differ from a vector lane's, and which pairs
# would land in the remainder depends on the list's length, which the trajectory must not
# (the skin, the blocks of the threaded kernel). So a chunk's touching pairs are padded to
# a multiple of PAD (pad_pairs), a multiple of any vector width times interleave LLVM picks
# here (AVX2: 4 doubles x at most 4), and the loop has no remainder to run.
PAD = 64

# law vector indices (engine.contact_law.LAW_*)
KN, GN, KT, GT, MUT, KR, GR, MUR, KO, GO, MUO = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10

# stats vector indices
ST_MAX_OVERLAP_RATIO = 0
ST_REBUILDS = 1
ST_STEPS = 2
ST_CONTACT_WORK = 3  # work of the contact forces on the particles since the reset, J
ST_PENDING_POWER = 4  # power at the start of a step interrupted by a list overflow
ST_SIZE = 5

# advance() status codes
DONE = 0
OVERFLOW = 1


@njit(inline="always", cache=True)
def cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(inline="always", cache=True)
def add_torques(ax, ay, az, s, tx, ty, tz, u, rx, ry, rz, ox, oy, oz):
    """((a + s t) + u r) + u o, term by term: a contact's sliding (lever s, t = n x f_t),
    rolling (lever u, r = n x f_r) and torsion (u, o = f_o) torques added to a."""
    return (((ax + s * tx) + u * rx) + u * ox, ((ay + s * ty) + u * ry) + u * oy,
            ((az + s * tz) + u * rz) + u * oz)


@njit(inline="always", cache=True)
def capped_spring(xx, xy, xz, vx, vy, vz, k, g, mu, inv_k, fn_abs):
    """Trial f = -k xi - g v; beyond mu |f_n| slide: cap f, reset xi to match (Luding 2008).

    inv_k = 1/k (0 for k = 0, where xi stores nothing). Written as selects, with no
    division in a branch, so that the pair loop vectorises (the scale's division is
    selected, not branched on)."""
    fx = -k * xx - g * vx
    fy = -k * xy - g * vy
    fz = -k * xz - g * vz
    f_sq = fx * fx + fy * fy + fz * fz
    cap = mu * fn_abs
    slip = f_sq > cap * cap
    scale = cap / math.sqrt(f_sq) if slip else 1.0
    fx *= scale
    fy *= scale
    fz *= scale
    xx = -(fx + g * vx) * inv_k if slip else xx
    xy = -(fy + g * vy) * inv_k if slip else xy
    xz = -(fz + g * vz) * inv_k if slip else xz
    return xx, xy, xz, fx, fy, fz


@njit(inline="always", cache=True)
def inverse(k):
    return 1.0 / k if k > 0.0 else 0.0


@njit(inline="always", cache=True)
def turn_with_contact(xx, xy, xz, nx, ny, nz, dvx, dvy, dvz, dt_over_d):
    """MercuryDPM's first-order rotation of a spring into the new tangent plane."""
    s = (xx * dvx + xy * dvy + xz * dvz) * dt_over_d
    return xx - s * nx, xy - s * ny, xz - s * nz


@njit(cache=True, parallel=THREADED)
def compute_forces(pos, vel, omg, rad, mass, frc, trq, nb_start, nb_j, pair_i, hist, pflag,
                   inc_start, slot_of, slot, w_axis, w_pos, w_sign, whist, wflag, wl_start, wl_w,
                   law, wlaw, gravity, dt, stats):
    """Forces and torques at the current positions with the (half-step) velocities.

    inc_start, slot_of, slot: the threaded kernel's incoming-pair index (build_incoming)
    and the other side of its block-crossing pairs; the serial kernel ignores them.
    """
    add_forces(True, pos, vel, omg, rad, mass, frc, trq, nb_start, nb_j, pair_i, hist, pflag,
               inc_start, slot_of, slot, w_axis, w_pos, w_sign, whist, wflag, wl_start, wl_w,
               law, wlaw, gravity, dt, stats)


@njit(cache=True, parallel=THREADED)
def add_forces(reset, pos, vel, omg, rad, mass, frc, trq, nb_start, nb_j, pair_i, hist, pflag,
               inc_start, slot_of, slot, w_axis, w_pos, w_sign, whist, wflag, wl_start, wl_w,
               law, wlaw, gravity, dt, stats):
    """compute_forces, from gravity alone (init_forces) if `reset`, else onto frc and trq
    as they are: advance's fused kick_kick_drift leaves them at gravity and no torque."""
    n = pos.shape[0]
    nw = w_axis.shape[0]
    max_ratio = stats[ST_MAX_OVERLAP_RATIO]
    if THREADED:
        n_blocks = (n + BLOCK - 1) // BLOCK
        worst = np.zeros(n_blocks)
        for b in prange(n_blocks):
            i0 = b * BLOCK
            i1 = min(n, i0 + BLOCK)
            if reset:
                init_forces(i0, i1, mass, gravity, frc, trq)
            r = pair_forces(nb_start[i0], nb_start[i1], i1, pos, vel, omg, rad, nb_j, pair_i, hist,
                            pflag, slot_of, slot, frc, trq, law, dt, 0.0)
            if nw > 0:
                r = wall_forces(i0, i1, pos, vel, omg, rad, frc, trq, w_axis, w_pos, w_sign,
                                whist, wflag, wl_start, wl_w, wlaw, dt, r)
            worst[b] = r
        for b in prange(n_blocks):
            gather_slots(b * BLOCK, min(n, (b + 1) * BLOCK), frc, trq, inc_start, slot)
        for b in range(n_blocks):
            if worst[b] > max_ratio:
                max_ratio = worst[b]
    else:
        if reset:
            init_forces(0, n, mass, gravity, frc, trq)
        max_ratio = pair_forces(0, nb_start[n], n, pos, vel, omg, rad, nb_j, pair_i, hist, pflag,
                                slot_of, slot, frc, trq, law, dt, max_ratio)
        if nw > 0:
            max_ratio = wall_forces(0, n, pos, vel, omg, rad, frc, trq, w_axis, w_pos, w_sign,
                                    whist, wflag, wl_start, wl_w, wlaw, dt, max_ratio)
    stats[ST_MAX_OVERLAP_RATIO] = max_ratio


@njit(cache=True)
def init_forces(i0, i1, mass, gravity, frc, trq):
    """Gravity and no torque on the particles in [i0, i1), before the contacts add theirs."""
    for i in range(i0, i1):
        frc[i, 0] = mass[i] * gravity[0]
        frc[i, 1] = mass[i] * gravity[1]
        frc[i, 2] = mass[i] * gravity[2]
        trq[i, 0] = 0.0
        trq[i, 1] = 0.0
        trq[i, 2] = 0.0


# rows of a chunk's pair terms: the force on i (its negative acts on j), the torque on i,
# the torque on j, and the overlap ratio
OUT_F, OUT_TI, OUT_TJ, OUT_RATIO, OUT_ROWS = 0, 3, 6, 9, 10
# listed pairs per chunk: a chunk's touching pairs, their springs and terms (about 0.2 MB)
# stay in cache from the pass that computes them to the pass that adds them
CHUNK = 2048
HISTORY = SLIDING or ROLLING or TORSION
# a threaded kernel's slot: the other side's force, and its torque where a mode has one
SLOT_WIDTH = 6 if HISTORY else 3


@njit(cache=True)
def pair_forces(p0, p1, i_end, pos, vel, omg, rad, nb_j, pair_i, hist, pflag, slot_of, slot, frc,
                trq, law, dt, max_ratio):
    """The listed pairs [p0, p1), a chunk at a time: the touching ones in list order
    (touching_pairs), their terms and advanced springs computed in one vectorised loop
    (pair_terms), the springs copied back into the history rows, the terms added to the
    particles in list order (add_pair_terms). Returns the largest overlap ratio.

    pair_terms gathers the springs from the history rows itself: copying them into columns
    first, in a loop of its own, cost about a fifth of a step at N = 1e5 (docs/benchmarks.md
    section k).

    Measured against computing every listed pair with the grazing ones masked to zero
    (springs kept in columns, no copies): that was 1.02x faster in a settled box (64% of
    the listed pairs touching) and 1.27x slower in the seed's flowing collapse (41%); this
    one beats the one-pass kernel before it in both (docs/benchmarks.md section j)."""
    now = np.empty(CHUNK, dtype=np.uint8)
    touch = np.empty(CHUNK + PAD, dtype=np.int64)
    ti = np.empty(CHUNK + PAD, dtype=np.int64)
    tj = np.empty(CHUNK + PAD, dtype=np.int64)
    springs = np.empty((HISTORY_WIDTH, CHUNK + PAD))
    terms = np.empty((OUT_ROWS, CHUNK + PAD))
    for c0 in range(p0, p1, CHUNK):
        c1 = min(p1, c0 + CHUNK)
        m = touching_pairs(c0, c1, pos, rad, nb_j, pair_i, hist, pflag, slot_of, slot, now, touch,
                           ti, tj)
        pair_terms(np.uint64(pad_pairs(m, ti, tj, touch)), ti, tj, touch, hist, pos, vel, omg, rad,
                   springs, terms, law, dt)
        if HISTORY:
            for q in range(m):
                p = touch[q]
                for c in range(HISTORY_WIDTH):
                    hist[p, c] = springs[c, q]
        max_ratio = add_pair_terms(m, touch, ti, tj, i_end, terms, slot_of, slot, frc, trq,
                                   max_ratio)
    return max_ratio


@njit(cache=True)
def touching_pairs(p0, p1, pos, rad, nb_j, pair_i, hist, pflag, slot_of, slot, now, touch, ti, tj):
    """The touching pairs of [p0, p1) into touch, ti, tj in list order (their count is
    returned); pflag[p] = touching; a pair that stopped touching loses its springs (and, in
    the threaded kernel, the other side in its slot, if it crosses blocks). The
    test runs vectorised (touch_flags); the compaction stores unconditionally and advances
    by the flag, so that touching and grazing pairs in no pattern cost no mispredicted
    branch."""
    touch_flags(np.uint64(p0), np.uint64(p1), pos, rad, nb_j, pair_i, now)
    m = 0
    for p in range(p0, p1):
        t = now[p - p0]
        # the contact just ended: one comparison of the two flags (0 or 1), rarely true, so
        # well predicted; `pflag[p] and not t` branched on pflag first, which is as random
        # as touching, and its mispredictions were 60% of this loop (docs/benchmarks.md n)
        if (HISTORY or THREADED) and pflag[p] > t:
            if HISTORY:
                for c in range(HISTORY_WIDTH):
                    hist[p, c] = 0.0
            if THREADED and slot_of[p] >= 0:
                for c in range(SLOT_WIDTH):
                    slot[slot_of[p], c] = 0.0
        pflag[p] = t
        ti[m] = pair_i[p]
        tj[m] = nb_j[p]
        touch[m] = p
        m += t
    return m


@njit(cache=True)
def pad_pairs(m, ti, tj, touch):
    """Repeat the last of the m touching pairs up to the next multiple of PAD (their terms
    are computed and never read); the padded count."""
    mp = (m + PAD - 1) // PAD * PAD
    for q in range(m, mp):
        ti[q] = ti[m - 1]
        tj[q] = tj[m - 1]
        touch[q] = touch[m - 1]
    return mp


class NoAliasCompiler(Compiler):
    """numba's pipeline with every array argument marked noalias: the kernel's arrays never
    overlap, and without the mark LLVM must assume the stores to the springs and terms may
    change pos or vel, which keeps it from vectorising the pair loop (docs/benchmarks.md)."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return super().define_pipelines()


@njit(cache=True, fastmath=EXACT, error_model="numpy", pipeline_class=NoAliasCompiler)
def touch_flags(p0, p1, pos, rad, nb_j, pair_i, flags):
    """flags[p - p0] = 1 if the listed pair p in [p0, p1) touches, else 0 (vectorised)."""
    for p in range(p0, p1):
        i = np.uint64(pair_i[p])  # unsigned: no wraparound test on each index (14% of this loop)
        j = np.uint64(nb_j[p])
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        rsum = rad[i] + rad[j]
        flags[p - p0] = 1 if dx * dx + dy * dy + dz * dz < rsum * rsum else 0


@njit(cache=True, fastmath=FAST, error_model="numpy", pipeline_class=NoAliasCompiler)
def pair_terms(m, ti, tj, touch, hist, pos, vel, omg, rad, springs, out, law, dt):
    """The touching pairs q < m (ti[q], tj[q]; m and the particle indices unsigned, so that
    numba tests no index for wraparound, which cost 6-8% of a step's pair forces, and m a
    multiple of PAD, so that every pair runs in the vector body): their force and torques
    into out[:, q], their springs read from hist[touch[q]] and written advanced into
    springs[:, q].

    Written for LLVM's loop vectoriser (four pairs per AVX2 instruction here): the
    particles and hist are only read (gathers), the springs and terms written are columns,
    and no division sits in a branch (error_model numpy: a division by zero gives inf/nan,
    which the guards report, instead of raising). Contact conventions:
    shared/reference/contact-law.md.
    """
    kn, gn = law[KN], law[GN]
    kt, gt, mut, ikt = law[KT], law[GT], law[MUT], inverse(law[KT])
    kr, gr, mur, ikr = law[KR], law[GR], law[MUR], inverse(law[KR])
    ko, go, muo, iko = law[KO], law[GO], law[MUO], inverse(law[KO])
    for q in range(m):
        i = np.uint64(ti[q])  # unsigned, as q: no index wraps
        j = np.uint64(tj[q])
        p = np.uint64(touch[q])
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        ri = rad[i]
        rj = rad[j]
        rsum = ri + rj
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv_d = 1.0 / d
        delta = rsum - d
        nx = dx * inv_d
        ny = dy * inv_d
        nz = dz * inv_d
        ai = ri - 0.5 * delta
        aj = rj - 0.5 * delta
        # relative velocity at the contact point: v_P(c) - v_I(c)
        wix, wiy, wiz = cross(omg[i, 0], omg[i, 1], omg[i, 2], nx, ny, nz)
        wjx, wjy, wjz = cross(omg[j, 0], omg[j, 1], omg[j, 2], nx, ny, nz)
        dvx = vel[i, 0] - vel[j, 0]
        dvy = vel[i, 1] - vel[j, 1]
        dvz = vel[i, 2] - vel[j, 2]
        vrx = dvx - ai * wix - aj * wjx
        vry = dvy - ai * wiy - aj * wjy
        vrz = dvz - ai * wiz - aj * wjz
        vn = vrx * nx + vry * ny + vrz * nz
        fn = kn * delta - gn * vn
        fx = fn * nx
        fy = fn * ny
        fz = fn * nz
        # the torque lever arms of the modes compiled out stay zero
        ctx, cty, ctz = 0.0, 0.0, 0.0
        crx, cry, crz = 0.0, 0.0, 0.0
        fox, foy, foz = 0.0, 0.0, 0.0
        d_eff = 0.0
        if HISTORY:
            fn_abs = abs(fn)
            dt_over_d = dt * inv_d
        if SLIDING:
            vtx = vrx - vn * nx
            vty = vry - vn * ny
            vtz = vrz - vn * nz
            sx, sy, sz = turn_with_contact(hist[p, T0], hist[p, T0 + 1], hist[p, T0 + 2],
                                           nx, ny, nz, dvx, dvy, dvz, dt_over_d)
            sx, sy, sz, ftx, fty, ftz = capped_spring(
                sx + vtx * dt, sy + vty * dt, sz + vtz * dt, vtx, vty, vtz, kt, gt, mut, ikt, fn_abs)
            springs[T0, q] = sx
            springs[T0 + 1, q] = sy
            springs[T0 + 2, q] = sz
            fx += ftx
            fy += fty
            fz += ftz
            ctx, cty, ctz = cross(nx, ny, nz, ftx, fty, ftz)
        if ROLLING or TORSION:
            d_eff = 2.0 * ri * rj / rsum
            dwx = omg[i, 0] - omg[j, 0]
            dwy = omg[i, 1] - omg[j, 1]
            dwz = omg[i, 2] - omg[j, 2]
        if ROLLING:
            ux, uy, uz = cross(nx, ny, nz, dwx, dwy, dwz)
            vrlx = -d_eff * ux
            vrly = -d_eff * uy
            vrlz = -d_eff * uz
            sx, sy, sz = turn_with_contact(hist[p, R0], hist[p, R0 + 1], hist[p, R0 + 2],
                                           nx, ny, nz, dvx, dvy, dvz, dt_over_d)
            sx, sy, sz, frx, fry, frz = capped_spring(
                sx + vrlx * dt, sy + vrly * dt, sz + vrlz * dt, vrlx, vrly, vrlz, kr, gr, mur, ikr,
                fn_abs)
            springs[R0, q] = sx
            springs[R0 + 1, q] = sy
            springs[R0 + 2, q] = sz
            crx, cry, crz = cross(nx, ny, nz, frx, fry, frz)
        if TORSION:
            wn = d_eff * (dwx * nx + dwy * ny + dwz * nz)
            von_x = wn * nx
            von_y = wn * ny
            von_z = wn * nz
            s = (hist[p, O0] + von_x * dt) * nx + (hist[p, O0 + 1] + von_y * dt) * ny \
                + (hist[p, O0 + 2] + von_z * dt) * nz
            sx, sy, sz, fox, foy, foz = capped_spring(
                s * nx, s * ny, s * nz, von_x, von_y, von_z, ko, go, muo, iko, fn_abs)
            springs[O0, q] = sx
            springs[O0 + 1, q] = sy
            springs[O0 + 2, q] = sz
        out[OUT_F, q] = fx
        out[OUT_F + 1, q] = fy
        out[OUT_F + 2, q] = fz
        if HISTORY:  # sliding, rolling, torsion (the one-pass kernel's order)
            out[OUT_TI, q] = (-ai * ctx + d_eff * crx) + d_eff * fox
            out[OUT_TI + 1, q] = (-ai * cty + d_eff * cry) + d_eff * foy
            out[OUT_TI + 2, q] = (-ai * ctz + d_eff * crz) + d_eff * foz
            out[OUT_TJ, q] = (-aj * ctx - d_eff * crx) - d_eff * fox
            out[OUT_TJ + 1, q] = (-aj * cty - d_eff * cry) - d_eff * foy
            out[OUT_TJ + 2, q] = (-aj * ctz - d_eff * crz) - d_eff * foz
        r_min = ri if ri < rj else rj
        out[OUT_RATIO, q] = delta / r_min


@njit(cache=True, fastmath=FAST)
def add_pair_terms(m, touch, ti, tj, i_end, out, slot_of, slot, frc, trq, max_ratio):
    """Add the terms of the touching pairs q < m to their particles in list order: both
    sides, except that the other side of a pair whose j is at or beyond i_end (the threaded
    kernel's block end) goes into its slot for gather_slots, the torque negated (gather_slots
    subtracts every slot, and x - (-t) is x + t to the last bit). Returns the largest
    overlap ratio."""
    for q in range(m):
        i = np.uint64(ti[q])  # unsigned indices: no wraparound tests (pair_terms)
        j = tj[q]
        ju = np.uint64(j)
        fx = out[OUT_F, q]
        fy = out[OUT_F + 1, q]
        fz = out[OUT_F + 2, q]
        frc[i, 0] += fx
        frc[i, 1] += fy
        frc[i, 2] += fz
        if HISTORY:
            trq[i, 0] += out[OUT_TI, q]
            trq[i, 1] += out[OUT_TI + 1, q]
            trq[i, 2] += out[OUT_TI + 2, q]
        if THREADED and j >= i_end:
            s = np.uint64(slot_of[touch[q]])
            slot[s, 0] = fx
            slot[s, 1] = fy
            slot[s, 2] = fz
            if HISTORY:
                slot[s, 3] = -out[OUT_TJ, q]
                slot[s, 4] = -out[OUT_TJ + 1, q]
                slot[s, 5] = -out[OUT_TJ + 2, q]
        else:
            frc[ju, 0] -= fx
            frc[ju, 1] -= fy
            frc[ju, 2] -= fz
            if HISTORY:
                trq[ju, 0] += out[OUT_TJ, q]
                trq[ju, 1] += out[OUT_TJ + 1, q]
                trq[ju, 2] += out[OUT_TJ + 2, q]
        if out[OUT_RATIO, q] > max_ratio:
            max_ratio = out[OUT_RATIO, q]
    return max_ratio


@njit(cache=True)
def gather_slots(i0, i1, frc, trq, inc_start, slot):
    """Threaded kernel: add to each particle k in [i0, i1) the other side of its pairs
    (i, k) from earlier blocks, by ascending i: slot rows [inc_start[k], inc_start[k + 1]).

    Every slot is subtracted, in order and without fastmath's reassociation: one that did
    not touch holds zero, and x - 0 is x, so the sum is that of the touching ones. Reading
    the rows in order, with no flag to test, replaced a gather through the pair index and
    a branch as random as touching (docs/benchmarks.md section n)."""
    for k in range(i0, i1):
        fx = frc[k, 0]
        fy = frc[k, 1]
        fz = frc[k, 2]
        tx = trq[k, 0]
        ty = trq[k, 1]
        tz = trq[k, 2]
        for q in range(inc_start[k], inc_start[k + 1]):
            fx -= slot[q, 0]
            fy -= slot[q, 1]
            fz -= slot[q, 2]
            if HISTORY:
                tx -= slot[q, 3]
                ty -= slot[q, 4]
                tz -= slot[q, 5]
        frc[k, 0] = fx
        frc[k, 1] = fy
        frc[k, 2] = fz
        trq[k, 0] = tx
        trq[k, 1] = ty
        trq[k, 2] = tz


@njit(cache=True)
def build_wall_list(pos, rad, margin, w_axis, w_pos, w_sign, wl_start, wl_w):
    """Each particle's walls nearer than its radius + margin, in wall order: rows
    [wl_start[i], wl_start[i + 1]) of wl_w (capacity particles x walls: never short). Built
    with the pair list, margin = skin: until the next rebuild a particle moves less than
    half the skin (advance's criterion), so no other wall can touch it. A particle's wall
    test then costs its listed walls, not all of them (docs/benchmarks.md section l)."""
    n = pos.shape[0]
    nw = w_axis.shape[0]
    m = 0
    for i in range(n):
        wl_start[i] = m
        reach = rad[i] + margin
        for w in range(nw):
            if not (w_sign[w] * (pos[i, w_axis[w]] - w_pos[w]) >= reach):  # NaN: listed
                wl_w[m] = w
                m += 1
    wl_start[n] = m


@njit(cache=True, fastmath=FAST, error_model="numpy")
def wall_forces(i0, i1, pos, vel, omg, rad, frc, trq, w_axis, w_pos, w_sign, whist, wflag,
                wl_start, wl_w, law, dt, max_ratio):
    """Planar axis-aligned walls: R_eff = r, m_eff = m, d_eff = 2r; n fixed, so no turning.
    Each particle against its listed walls (build_wall_list), in wall order."""
    kn = law[KN]
    gn = law[GN]
    ikt, ikr, iko = inverse(law[KT]), inverse(law[KR]), inverse(law[KO])
    for i in range(np.uint64(i0), np.uint64(i1)):  # unsigned indices: no wraparound tests
        ri = rad[i]
        for q in range(np.uint64(wl_start[i]), np.uint64(wl_start[i + np.uint64(1)])):
            w = np.uint64(wl_w[q])
            ax = w_axis[w]
            sg = w_sign[w]
            dist = sg * (pos[i, np.uint64(ax)] - w_pos[w])
            if dist >= ri:
                if SLIDING or ROLLING or TORSION:
                    if wflag[i, w]:
                        for c in range(HISTORY_WIDTH):
                            whist[i, w, c] = 0.0
                        wflag[i, w] = 0
                continue
            delta = ri - dist
            ratio = delta / ri
            if ratio > max_ratio:
                max_ratio = ratio
            nx = sg if ax == 0 else 0.0
            ny = sg if ax == 1 else 0.0
            nz = sg if ax == 2 else 0.0
            a = ri - 0.5 * delta
            wx, wy, wz = cross(omg[i, 0], omg[i, 1], omg[i, 2], nx, ny, nz)
            vrx = vel[i, 0] - a * wx
            vry = vel[i, 1] - a * wy
            vrz = vel[i, 2] - a * wz
            vn = vrx * nx + vry * ny + vrz * nz
            fn = kn * delta - gn * vn
            fx = fn * nx
            fy = fn * ny
            fz = fn * nz
            if SLIDING or ROLLING or TORSION:
                fn_abs = abs(fn)
                wflag[i, w] = 1
            if SLIDING:
                vtx = vrx - vn * nx
                vty = vry - vn * ny
                vtz = vrz - vn * nz
                sx, sy, sz, ftx, fty, ftz = capped_spring(
                    whist[i, w, T0] + vtx * dt, whist[i, w, T0 + 1] + vty * dt,
                    whist[i, w, T0 + 2] + vtz * dt, vtx, vty, vtz,
                    law[KT], law[GT], law[MUT], ikt, fn_abs)
                whist[i, w, T0] = sx
                whist[i, w, T0 + 1] = sy
                whist[i, w, T0 + 2] = sz
                fx += ftx
                fy += fty
                fz += ftz
                cx, cy, cz = cross(nx, ny, nz, ftx, fty, ftz)
                trq[i, 0] -= a * cx
                trq[i, 1] -= a * cy
                trq[i, 2] -= a * cz
            if ROLLING or TORSION:
                d_eff = 2.0 * ri
            if ROLLING:
                ux, uy, uz = cross(nx, ny, nz, omg[i, 0], omg[i, 1], omg[i, 2])
                vrlx = -d_eff * ux
                vrly = -d_eff * uy
                vrlz = -d_eff * uz
                sx, sy, sz, frx, fry, frz = capped_spring(
                    whist[i, w, R0] + vrlx * dt, whist[i, w, R0 + 1] + vrly * dt,
                    whist[i, w, R0 + 2] + vrlz * dt, vrlx, vrly, vrlz,
                    law[KR], law[GR], law[MUR], ikr, fn_abs)
                whist[i, w, R0] = sx
                whist[i, w, R0 + 1] = sy
                whist[i, w, R0 + 2] = sz
                cx, cy, cz = cross(nx, ny, nz, frx, fry, frz)
                trq[i, 0] += d_eff * cx
                trq[i, 1] += d_eff * cy
                trq[i, 2] += d_eff * cz
            if TORSION:
                wn = d_eff * (omg[i, 0] * nx + omg[i, 1] * ny + omg[i, 2] * nz)
                von_x = wn * nx
                von_y = wn * ny
                von_z = wn * nz
                s = (whist[i, w, O0] + von_x * dt) * nx + (whist[i, w, O0 + 1] + von_y * dt) * ny \
                    + (whist[i, w, O0 + 2] + von_z * dt) * nz
                sx, sy, sz, fox, foy, foz = capped_spring(
                    s * nx, s * ny, s * nz, von_x, von_y, von_z,
                    law[KO], law[GO], law[MUO], iko, fn_abs)
                whist[i, w, O0] = sx
                whist[i, w, O0 + 1] = sy
                whist[i, w, O0 + 2] = sz
                trq[i, 0] += d_eff * fox
                trq[i, 1] += d_eff * foy
                trq[i, 2] += d_eff * foz
            frc[i, 0] += fx
            frc[i, 1] += fy
            frc[i, 2] += fz
    return max_ratio


@njit(cache=True, parallel=THREADED)
def half_kick(vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass, gravity, measure_after):
    """v += dt/2 F/m, w += dt/2 T/I; returns the contact forces' power at the half-step
    velocity (measured after this kick when it starts a step, before it when it ends one).

    Summing dt/2 (P_n + P_n+1) with the half-step velocities is the trapezoid rule that
    velocity Verlet itself follows, so contact work and kinetic energy agree to a bounded,
    non-accumulating O(dt^2) (engine.simulation.Simulation.dissipated_energy_j).
    The threaded kernel sums the power per block, then the blocks in order.
    """
    n = vel.shape[0]
    if THREADED:
        n_blocks = (n + BLOCK - 1) // BLOCK
        part = np.zeros(n_blocks)
        for b in prange(n_blocks):
            part[b] = kick_range(b * BLOCK, min(n, (b + 1) * BLOCK), vel, omg, frc, trq,
                                 inv_mass, inv_inertia, half_dt, mass, gravity, measure_after)
        power = 0.0
        for b in range(n_blocks):
            power += part[b]
        return power
    return kick_range(0, n, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass, gravity,
                      measure_after)


@njit(cache=True)
def kick_range(i0, i1, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass, gravity,
               measure_after):
    """half_kick for the particles in [i0, i1); returns their power."""
    power = 0.0
    for i in range(i0, i1):
        a = half_dt * inv_mass[i]
        b = half_dt * inv_inertia[i]
        if not measure_after:
            for c in range(3):
                power += (frc[i, c] - mass[i] * gravity[c]) * vel[i, c] + trq[i, c] * omg[i, c]
        for c in range(3):
            vel[i, c] += a * frc[i, c]
            omg[i, c] += b * trq[i, c]
        if measure_after:
            for c in range(3):
                power += (frc[i, c] - mass[i] * gravity[c]) * vel[i, c] + trq[i, c] * omg[i, c]
    return power


@njit(cache=True, parallel=THREADED)
def kick_kick_drift(pos, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass, gravity,
                    pos_ref, dt):
    """The end of one step and the start of the next in one pass over the particles:
    half_kick ending a step, half_kick starting the next, drift; it also leaves frc and trq
    at gravity and no torque, as init_forces would before the next force evaluation
    (advance's add_forces then starts from them). Each particle's arithmetic and each sum's
    order are those of the separate calls, so the trajectory is bitwise theirs; the arrays
    are read once instead of four times. Returns (power at the end of the
    step, power at the start of the next, largest squared displacement)."""
    n = vel.shape[0]
    if THREADED:
        n_blocks = (n + BLOCK - 1) // BLOCK
        p_end = np.zeros(n_blocks)
        p_start = np.zeros(n_blocks)
        part = np.zeros(n_blocks)
        for b in prange(n_blocks):
            p_end[b], p_start[b], part[b] = kick_kick_drift_range(
                b * BLOCK, min(n, (b + 1) * BLOCK), pos, vel, omg, frc, trq, inv_mass,
                inv_inertia, half_dt, mass, gravity, pos_ref, dt)
        power_end = 0.0
        power_start = 0.0
        worst = 0.0
        for b in range(n_blocks):
            power_end += p_end[b]
            power_start += p_start[b]
            worst = max(worst, part[b])
        return power_end, power_start, worst
    return kick_kick_drift_range(0, n, pos, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt,
                                 mass, gravity, pos_ref, dt)


@njit(cache=True, pipeline_class=NoAliasCompiler)
def kick_kick_drift_range(i0, i1, pos, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass,
                          gravity, pos_ref, dt):
    """kick_range (power before), kick_range (power after), init_forces and drift_range,
    particle by particle, for the particles in [i0, i1)."""
    power_end = 0.0
    power_start = 0.0
    worst = 0.0
    for i in range(np.uint64(i0), np.uint64(i1)):  # unsigned: no wraparound tests
        a = half_dt * inv_mass[i]
        b = half_dt * inv_inertia[i]
        for c in range(3):
            power_end += (frc[i, c] - mass[i] * gravity[c]) * vel[i, c] + trq[i, c] * omg[i, c]
        for c in range(3):
            vel[i, c] += a * frc[i, c]
            omg[i, c] += b * trq[i, c]
        for c in range(3):
            vel[i, c] += a * frc[i, c]
            omg[i, c] += b * trq[i, c]
        for c in range(3):
            power_start += (frc[i, c] - mass[i] * gravity[c]) * vel[i, c] + trq[i, c] * omg[i, c]
        for c in range(3):  # init_forces for the next force evaluation, read here for the last time
            frc[i, c] = mass[i] * gravity[c]
            trq[i, c] = 0.0
        s = 0.0  # drift_range's arithmetic, written out: a call a particle with array
        for c in range(3):  # arguments counts their references (docs/benchmarks.md q)
            pos[i, c] += dt * vel[i, c]
            e = pos[i, c] - pos_ref[i, c]
            s += e * e
        if s > worst:
            worst = s
    return power_end, power_start, worst


@njit(cache=True, parallel=THREADED)
def drift(pos, vel, pos_ref, dt):
    """x += v dt; returns the largest squared displacement since the last list build."""
    n = pos.shape[0]
    if THREADED:
        n_blocks = (n + BLOCK - 1) // BLOCK
        part = np.zeros(n_blocks)
        for b in prange(n_blocks):
            part[b] = drift_range(b * BLOCK, min(n, (b + 1) * BLOCK), pos, vel, pos_ref, dt)
        worst = 0.0
        for b in range(n_blocks):
            worst = max(worst, part[b])
        return worst
    return drift_range(0, n, pos, vel, pos_ref, dt)


@njit(cache=True)
def drift_range(i0, i1, pos, vel, pos_ref, dt):
    worst = 0.0
    for i in range(i0, i1):
        s = 0.0
        for c in range(3):
            pos[i, c] += dt * vel[i, c]
            e = pos[i, c] - pos_ref[i, c]
            s += e * e
        if s > worst:
            worst = s
    return worst


@njit(cache=True, nogil=True)  # another thread may run meanwhile (runout.cli preloads the plots')
def advance(n_steps, resume_midstep, pos, vel, omg, frc, trq, rad, mass, inv_mass, inv_inertia,
            pos_ref, nb_start, nb_j, pair_i, hist, pflag, scratch_start, scratch_j, scratch_hist,
            scratch_flag, inc_start, slot_of, slot, w_axis, w_pos, w_sign, whist, wflag, wl_start,
            wl_w, law, wlaw, gravity, dt, skin, stats):
    """Velocity Verlet for n_steps: half kick, drift, [rebuild], forces, half kick.

    Between two steps of one call the closing half kick and the next step's half kick,
    forces' reset (init_forces) and drift run as one pass (kick_kick_drift), bitwise the
    same as the separate calls.
    Returns (status, steps_done). On OVERFLOW the current step is half done (kicked and
    drifted, list not rebuilt): the caller grows the list buffers, rebuilds, and calls
    again with resume_midstep=True.
    """
    half_dt = 0.5 * dt
    limit_sq = (0.5 * skin) ** 2
    done = 0
    started = False  # this step's opening kick and drift done by the last step's fused pass
    power_next = 0.0
    worst_next = 0.0
    while done < n_steps:
        if resume_midstep:  # the caller already kicked and drifted this step
            power_start = stats[ST_PENDING_POWER]
            worst = limit_sq + 1.0
            resume_midstep = False
        elif started:
            power_start = power_next
            worst = worst_next
        else:
            power_start = half_kick(vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass,
                                    gravity, True)
            worst = drift(pos, vel, pos_ref, dt)
        if worst > limit_sq:
            count = rebuild(pos, rad, skin, nb_start, nb_j, pair_i, hist, pflag, scratch_start,
                            scratch_j, scratch_hist, scratch_flag, pos_ref, inc_start, slot_of,
                            slot)
            if count < 0:
                stats[ST_PENDING_POWER] = power_start
                return OVERFLOW, done
            build_wall_list(pos, rad, skin, w_axis, w_pos, w_sign, wl_start, wl_w)
            stats[ST_REBUILDS] += 1.0
        # frc and trq are at gravity and no torque after the fused pass (started)
        add_forces(not started, pos, vel, omg, rad, mass, frc, trq, nb_start, nb_j, pair_i, hist,
                   pflag, inc_start, slot_of, slot, w_axis, w_pos, w_sign, whist, wflag, wl_start,
                   wl_w, law, wlaw, gravity, dt, stats)
        if done + 1 < n_steps:
            power_end, power_next, worst_next = kick_kick_drift(
                pos, vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass, gravity, pos_ref,
                dt)
            started = True
        else:
            power_end = half_kick(vel, omg, frc, trq, inv_mass, inv_inertia, half_dt, mass,
                                  gravity, False)
        stats[ST_CONTACT_WORK] += half_dt * (power_start + power_end)
        done += 1
        stats[ST_STEPS] += 1.0
    return DONE, done


@njit(cache=True)
def build_pairs(pos, rad, skin, out_start, out_j):
    """Verlet list i<j with d < r_i + r_j + skin from a cell list; per-i lists sorted by j.

    Cells have the edge 2 r_max + skin, so every candidate is in the 27 surrounding
    cells for any size ratio. The particles are counting-sorted into their cells and each
    pair of cells is visited once (a cell, then its 13 forward neighbours: half the
    candidates of a full 27-cell sweep); each pair found goes to the row of its smaller
    index, and the rows are sorted. Returns the pair count, or -(needed) if out_j is too
    small.
    """
    n = pos.shape[0]
    if n == 0:
        out_start[0] = 0
        return 0
    r_max = 0.0
    lo = np.empty(3)
    hi = np.empty(3)
    for c in range(3):
        lo[c] = pos[0, c]
        hi[c] = pos[0, c]
    for i in range(n):
        if rad[i] > r_max:
            r_max = rad[i]
        for c in range(3):
            if pos[i, c] < lo[c]:
                lo[c] = pos[i, c]
            if pos[i, c] > hi[c]:
                hi[c] = pos[i, c]
    h = 2.0 * r_max + skin
    dims = np.empty(3, dtype=np.int64)
    # keep the grid within memory even if a particle flies far away
    while True:
        total = 1
        for c in range(3):
            dims[c] = max(1, int((hi[c] - lo[c]) / h) + 1)
            total *= dims[c]
        if total <= 4 * n + 64:
            break
        h *= 1.5
    d0, d1, d2 = dims[0], dims[1], dims[2]
    # counting sort into cells, ascending index within a cell
    cid = np.empty(n, dtype=np.int64)
    cstart = np.zeros(total + 1, dtype=np.int64)
    for i in range(n):
        cx = min(d0 - 1, int((pos[i, 0] - lo[0]) / h))
        cy = min(d1 - 1, int((pos[i, 1] - lo[1]) / h))
        cz = min(d2 - 1, int((pos[i, 2] - lo[2]) / h))
        k = (cx * d1 + cy) * d2 + cz
        cid[i] = k
        cstart[k + 1] += 1
    for k in range(total):
        cstart[k + 1] += cstart[k]
    fill = cstart[:total].copy()
    member = np.empty(n, dtype=np.int64)
    cpos = np.empty((n, 4))
    for i in range(n):
        q = fill[cid[i]]
        fill[cid[i]] += 1
        member[q] = i
        cpos[q, 0] = pos[i, 0]
        cpos[q, 1] = pos[i, 1]
        cpos[q, 2] = pos[i, 2]
        cpos[q, 3] = rad[i]
    # the 13 forward neighbour offsets (the other 13 are their negatives)
    offs = np.empty((13, 3), dtype=np.int64)
    m = 0
    for ox in range(-1, 2):
        for oy in range(-1, 2):
            for oz in range(-1, 2):
                if 9 * ox + 3 * oy + oz > 0:
                    offs[m, 0] = ox
                    offs[m, 1] = oy
                    offs[m, 2] = oz
                    m += 1
    # pairs as found, into the rows of their smaller index afterwards
    # (int32: 8 bytes a pair found, about 64 a particle, while the list is built)
    cap_tmp = 8 * n + 64
    pa = np.empty(cap_tmp, dtype=np.int32)
    pb = np.empty(cap_tmp, dtype=np.int32)
    found = 0
    for cx in range(d0):
        for cy in range(d1):
            for cz in range(d2):
                k = (cx * d1 + cy) * d2 + cz
                s0 = cstart[k]
                s1 = cstart[k + 1]
                if s0 == s1:
                    continue
                for o in range(-1, 13):
                    if o < 0:
                        k2 = k
                    else:
                        ex = cx + offs[o, 0]
                        ey = cy + offs[o, 1]
                        ez = cz + offs[o, 2]
                        if ex < 0 or ex >= d0 or ey < 0 or ey >= d1 or ez < 0 or ez >= d2:
                            continue
                        k2 = (ex * d1 + ey) * d2 + ez
                    t1 = cstart[k2 + 1]
                    for a in range(s0, s1):
                        xa = cpos[a, 0]
                        ya = cpos[a, 1]
                        za = cpos[a, 2]
                        ra = cpos[a, 3]
                        b0 = a + 1 if o < 0 else cstart[k2]
                        for b in range(b0, t1):
                            dx = xa - cpos[b, 0]
                            dy = ya - cpos[b, 1]
                            dz = za - cpos[b, 2]
                            cut = ra + cpos[b, 3] + skin  # rad[i] + rad[j] + skin, as ever
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if found == cap_tmp:
                                    cap_tmp *= 2
                                    bigger = np.empty(cap_tmp, dtype=np.int32)
                                    bigger[:found] = pa[:found]
                                    pa = bigger
                                    bigger = np.empty(cap_tmp, dtype=np.int32)
                                    bigger[:found] = pb[:found]
                                    pb = bigger
                                pa[found] = member[a]
                                pb[found] = member[b]
                                found += 1
    for i in range(n + 1):
        out_start[i] = 0
    for f in range(found):
        out_start[min(pa[f], pb[f]) + 1] += 1
    for i in range(n):
        out_start[i + 1] += out_start[i]
    cap = out_j.shape[0]
    if found > cap:
        return -found
    cursor = out_start[:n].copy()
    for f in range(found):
        i = min(pa[f], pb[f])
        out_j[cursor[i]] = max(pa[f], pb[f])
        cursor[i] += 1
    # insertion sort of each row: rows are short
    for i in range(n):
        r0 = out_start[i]
        for a in range(r0 + 1, out_start[i + 1]):
            v = out_j[a]
            b = a - 1
            while b >= r0 and out_j[b] > v:
                out_j[b + 1] = out_j[b]
                b -= 1
            out_j[b + 1] = v
    return found


@njit(cache=True, parallel=THREADED)
def carry_history(old_start, old_j, old_hist, old_flag, new_start, new_j, new_hist, new_flag):
    """Copy each surviving pair's springs into the new list (both lists sorted per i)."""
    n = new_start.shape[0] - 1
    for i in prange(n):
        a = old_start[i]
        a_end = old_start[i + 1]
        for p in range(new_start[i], new_start[i + 1]):
            j = new_j[p]
            while a < a_end and old_j[a] < j:
                a += 1
            if a < a_end and old_j[a] == j:
                for c in range(HISTORY_WIDTH):
                    new_hist[p, c] = old_hist[a, c]
                new_flag[p] = old_flag[a]
            else:
                for c in range(HISTORY_WIDTH):
                    new_hist[p, c] = 0.0
                new_flag[p] = 0


@njit(cache=True)
def build_incoming(nb_start, nb_j, inc_start, slot_of, slot):
    """The threaded kernel's slots of the pairs that cross a block: the pairs p = (i, k)
    with i in a block before k's get the slot rows [inc_start[k], inc_start[k + 1]), by
    ascending i, the order gather_slots adds them in; slot_of[p] is p's row (-1 for a pair
    within a block). Every used row starts at zero (no pair has touched since)."""
    n = nb_start.shape[0] - 1
    for k in range(n + 1):
        inc_start[k] = 0
    for i in range(n):
        end = (i // BLOCK + 1) * BLOCK
        for p in range(nb_start[i], nb_start[i + 1]):
            if nb_j[p] >= end:
                inc_start[nb_j[p] + 1] += 1
    for k in range(n):
        inc_start[k + 1] += inc_start[k]
    cursor = inc_start[:n].copy()
    for i in range(n):
        end = (i // BLOCK + 1) * BLOCK
        for p in range(nb_start[i], nb_start[i + 1]):
            k = nb_j[p]
            if k >= end:
                slot_of[p] = cursor[k]
                cursor[k] += 1
            else:
                slot_of[p] = -1
    for q in range(inc_start[n]):
        for c in range(SLOT_WIDTH):
            slot[q, c] = 0.0


@njit(cache=True, parallel=THREADED)
def rebuild(pos, rad, skin, nb_start, nb_j, pair_i, hist, pflag, scratch_start, scratch_j,
            scratch_hist, scratch_flag, pos_ref, inc_start, slot_of, slot):
    """New Verlet list with history carried over and each pair's row index pair_i; -1 if
    the buffers are too small. The threaded kernel also
    rebuilds the incoming-pair index and its slots (inc_start, slot_of, slot)."""
    count = build_pairs(pos, rad, skin, scratch_start, scratch_j)
    if count < 0:
        return -1
    carry_history(nb_start, nb_j, hist, pflag, scratch_start, scratch_j, scratch_hist, scratch_flag)
    n = pos.shape[0]
    for i in range(n + 1):
        nb_start[i] = scratch_start[i]
    for p in prange(count):
        nb_j[p] = scratch_j[p]
        pflag[p] = scratch_flag[p]
        for c in range(HISTORY_WIDTH):
            hist[p, c] = scratch_hist[p, c]
    for i in prange(n):
        for p in range(nb_start[i], nb_start[i + 1]):
            pair_i[p] = i
        for c in range(3):
            pos_ref[i, c] = pos[i, c]
    if THREADED:
        build_incoming(nb_start, nb_j, inc_start, slot_of, slot)
    return count


@njit(cache=True)
def contact_energy(pos, rad, nb_start, nb_j, hist, w_axis, w_pos, w_sign, whist, law, wlaw):
    """Elastic energy stored in all springs (normal, sliding, rolling, torsion), in J."""
    e = 0.0
    n = pos.shape[0]
    for i in range(n):
        for p in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[p]
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2
                          + (pos[i, 2] - pos[j, 2]) ** 2)
            delta = rad[i] + rad[j] - d
            if delta > 0.0:
                e += 0.5 * law[KN] * delta * delta
                e += _spring_energy(hist, p, law)
        for w in range(w_axis.shape[0]):
            delta = rad[i] - w_sign[w] * (pos[i, w_axis[w]] - w_pos[w])
            if delta > 0.0:
                e += 0.5 * wlaw[KN] * delta * delta
                e += _spring_energy(whist[i], w, wlaw)
    return e


@njit(cache=True)
def all_finite(pos, vel, omg):
    """Whether every coordinate of the state is finite (Simulation.check_finite, after every
    chunk): one compiled pass, 1 us at N = 500 where three numpy sums took 18."""
    for i in range(pos.shape[0]):
        for c in range(3):
            if not (math.isfinite(pos[i, c]) and math.isfinite(vel[i, c]) and math.isfinite(omg[i, c])):
                return False
    return True


@njit(cache=True)
def max_overlap_ratio(pos, rad, nb_start, nb_j, w_axis, w_pos, w_sign):
    """Largest overlap / smaller radius of the current configuration, as compute_forces
    records it; a diagnostic: it only reads, so asking never changes a trajectory."""
    worst = 0.0
    for i in range(pos.shape[0]):
        for p in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[p]
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2
                          + (pos[i, 2] - pos[j, 2]) ** 2)
            worst = max(worst, (rad[i] + rad[j] - d) / min(rad[i], rad[j]))
        for w in range(w_axis.shape[0]):
            delta = rad[i] - w_sign[w] * (pos[i, w_axis[w]] - w_pos[w])
            worst = max(worst, delta / rad[i])
    return worst


@njit(inline="always", cache=True)
def _spring_energy(h, p, law):
    e = 0.0
    if SLIDING:
        e += 0.5 * law[KT] * (h[p, T0] ** 2 + h[p, T0 + 1] ** 2 + h[p, T0 + 2] ** 2)
    if ROLLING:
        e += 0.5 * law[KR] * (h[p, R0] ** 2 + h[p, R0 + 1] ** 2 + h[p, R0 + 2] ** 2)
    if TORSION:
        e += 0.5 * law[KO] * (h[p, O0] ** 2 + h[p, O0 + 1] ** 2 + h[p, O0 + 2] ** 2)
    return e
