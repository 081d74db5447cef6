"""The spring-dashpot with a Coulomb cap that every law's sliding, rolling and twisting
modes share (Luding 2008; MercuryDPM's convention, shared/reference/contact-law.md): a law
gives its constants (k, gamma, mu, 1/k) per contact, this computes."""

import math

from numba import njit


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
    # the reset spring formed whether or not the contact slips, and then selected: formed
    # inside the select, its load of inv_k (a law's constant) sank into a branch, and under
    # Haswell's cost model LLVM no longer vectorised the pair loop (Zen 3: pair_forces 27 ->
    # 50 us a step; docs/benchmarks.md, "Why the kernel is as it is: the reset spring
    # formed unconditionally")
    rx = -(fx + g * vx) * inv_k
    ry = -(fy + g * vy) * inv_k
    rz = -(fz + g * vz) * inv_k
    xx = rx if slip else xx
    xy = ry if slip else xy
    xz = rz if slip else xz
    return xx, xy, xz, fx, fy, fz


@njit(inline="always", cache=True)
def spring_constants(c, first):
    """(k, gamma, mu, 1/k) of a spring-dashpot-slider stored as four constants from c[first]
    (a law's rolling and torsion modes, given as such)."""
    return c[first], c[first + 1], c[first + 2], c[first + 3]


def inverse(k: float) -> float:
    """1/k, or 0 for k = 0 (a mode with no spring stores nothing)."""
    return 1.0 / k if k > 0.0 else 0.0
