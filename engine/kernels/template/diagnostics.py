"""Diagnostics: the elastic energy of the contacts (the energy account's and the guards'),
whether the state is finite, the largest overlap. They only read the state, so asking never
changes a trajectory."""

import math

from numba import njit

from .flags import *  # noqa: F401,F403


@njit(inline="always", cache=True)
def spring_energy(c, a, m_eff, h, p):
    """1/2 k |xi|^2 of the springs of the modes compiled in, k the law's at contact scale a."""
    e = 0.0
    if SLIDING:
        e += 0.5 * law.sliding_constants(c, a, m_eff)[0] * (h[p, T0] ** 2 + h[p, T0 + 1] ** 2 + h[p, T0 + 2] ** 2)
    if ROLLING:
        e += 0.5 * law.rolling_constants(c, a, m_eff)[0] * (h[p, R0] ** 2 + h[p, R0 + 1] ** 2 + h[p, R0 + 2] ** 2)
    if TORSION:
        e += 0.5 * law.torsion_constants(c, a, m_eff)[0] * (h[p, O0] ** 2 + h[p, O0 + 1] ** 2 + h[p, O0 + 2] ** 2)
    return e


@njit(cache=True)
def contact_energy(pos, rad, mass, nb_start, nb_j, hist, w_axis, w_pos, w_sign, whist, law_c, wlaw_c):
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
                r_eff = rad[i] * rad[j] / (rad[i] + rad[j])
                m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
                e += law.normal_energy(law_c, delta, r_eff)
                e += spring_energy(law_c, law.contact_scale(law_c, delta, r_eff), m_eff, hist, p)
        for w in range(w_axis.shape[0]):
            delta = rad[i] - w_sign[w] * (pos[i, w_axis[w]] - w_pos[w])
            if delta > 0.0:
                e += law.normal_energy(wlaw_c, delta, rad[i])
                e += spring_energy(wlaw_c, law.contact_scale(wlaw_c, delta, rad[i]), mass[i], whist[i], w)
    return e


@njit(inline="always", cache=True)
def _capped_spring_energy(k, mu, ik, f_el, h, p, first, counted):
    """(1/2 k |xi|^2, its recoverable part): at most (mu f_el)^2 / (2 k) where counted."""
    s = 0.5 * k * (h[p, first] ** 2 + h[p, first + 1] ** 2 + h[p, first + 2] ** 2)
    return s, (min(s, (mu * f_el) ** 2 * 0.5 * ik) if counted != 0.0 else 0.0)


@njit(inline="always", cache=True)
def _capped_energies(c, delta, r_eff, m_eff, h, p, counted):
    """(stored, recoverable) of one contact: the normal energy plus each spring's
    1/2 k |xi|^2; the recoverable one counts each counted spring (counted[mode] != 0) at most
    up to its static cap (mu f_el)^2 / (2 k), f_el the elastic normal force."""
    stored = recoverable = law.normal_energy(c, delta, r_eff)
    a = law.contact_scale(c, delta, r_eff)
    f_el = law.elastic_normal_force(c, delta, r_eff)
    if SLIDING:
        k, g, mu, ik = law.sliding_constants(c, a, m_eff)
        s, r = _capped_spring_energy(k, mu, ik, f_el, h, p, T0, counted[0])
        stored += s
        recoverable += r
    if ROLLING:
        k, g, mu, ik = law.rolling_constants(c, a, m_eff)
        s, r = _capped_spring_energy(k, mu, ik, f_el, h, p, R0, counted[1])
        stored += s
        recoverable += r
    if TORSION:
        k, g, mu, ik = law.torsion_constants(c, a, m_eff)
        s, r = _capped_spring_energy(k, mu, ik, f_el, h, p, O0, counted[2])
        stored += s
        recoverable += r
    return stored, recoverable


@njit(cache=True)
def elastic_energies(pos, rad, mass, nb_start, nb_j, hist, w_axis, w_pos, w_sign, whist, law_c,
                     wlaw_c, counted, wcounted):
    """(stored, recoverable) elastic energy of every contact (engine.guards): the pairs, then
    each wall's contacts. counted / wcounted: per mode (sliding, rolling, torsion) whether its
    spring counts towards the recoverable energy (a mode the pair or wall law exerts)."""
    stored = 0.0
    e = 0.0
    n = rad.shape[0]
    for i in range(n):
        for p in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[p]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            delta = rad[i] + rad[j] - math.sqrt(dx * dx + dy * dy + dz * dz)
            if delta > 0.0:
                s, r = _capped_energies(law_c, delta, rad[i] * rad[j] / (rad[i] + rad[j]),
                                        mass[i] * mass[j] / (mass[i] + mass[j]), hist, p, counted)
                stored += s
                e += r
    for w in range(w_axis.shape[0]):
        axis, plane, sign = w_axis[w], w_pos[w], w_sign[w]
        for i in range(n):
            delta = rad[i] - sign * (pos[i, axis] - plane)
            if delta > 0.0:
                s, r = _capped_energies(wlaw_c, delta, rad[i], mass[i], whist[i], w, wcounted)
                stored += s
                e += r
    return stored, e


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
