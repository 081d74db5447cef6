"""Contact time and the stable time step of our velocity Verlet for the stiffest contact.

The kernels (engine/kernels/template/) do half kick, drift, forces, half kick, and the
forces of step n+1 see the positions x_{n+1} but the half-step velocity v_{n+1/2}. Merged
into leapfrog form, one step of a linear contact M x'' = -K x - C x' is

    v_{n+1/2} = v_{n-1/2} - dt M^-1 (K x_n + C v_{n-1/2}),   x_{n+1} = x_n + dt v_{n+1/2}

(the dashpot lags half a step). For one oscillator x'' + 2 zeta w x' + w^2 x = 0 the
amplification matrix has det = 1 - 2 zeta w dt and trace = 2 - (w dt)^2 - 2 zeta w dt,
and the Jury conditions give stability for w dt <= 2 (sqrt(1 + zeta^2) - zeta): 2/w when
undamped, 2 m/gamma when heavily over-damped (docs/stability.md has the derivation).

Sliding and rolling springs of one contact are coupled through the spin, so they are
reduced together: their limit is the largest dt for which the spectral radius of the exact
one-step matrix of the linearised (sticking) contact stays <= 1. Torsion is decoupled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact import hertz_mindlin as hm
from .contact_law import ContactLaw, FrictionSpring, collision_time_s, pair_effective_mass_kg, restitution


@dataclass(frozen=True)
class ContactMode:
    """One spring (or coupled pair of springs) of one contact type, reduced to an oscillator."""

    name: str  # e.g. "particle-particle normal"
    omega_rad_s: float  # highest undamped angular frequency of the mode
    zeta: float  # damping ratio of that mode
    dt_limit_s: float  # largest stable dt of the integrator for this mode alone


@dataclass(frozen=True)
class ContactTiming:
    """What the time step is derived from."""

    collision_time_s: float  # of the lightest contact; inf if over-damped
    restitution: float
    limiting_contact: str  # "particle-particle" or "particle-wall"
    reference_time_s: float  # t_c, or the undamped half period pi/omega_0 when over-damped
    modes: tuple[ContactMode, ...]

    @property
    def stable_dt_s(self) -> float:
        return min(m.dt_limit_s for m in self.modes)

    @property
    def limiting_mode(self) -> ContactMode:
        return min(self.modes, key=lambda m: m.dt_limit_s)

    @property
    def max_omega_rad_s(self) -> float:
        return max((m.omega_rad_s for m in self.modes), default=0.0)


def verlet_damped_limit_s(omega_rad_s: float, zeta: float) -> float:
    """Largest stable dt of our Verlet on a damped oscillator: 2(sqrt(1+z^2)-z)/omega."""
    if omega_rad_s <= 0.0:
        return math.inf
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega_rad_s


def reference_time_s(stiffness_n_m: float, damping_n_s_m: float, effective_mass_kg: float) -> float:
    """t_c when the contact oscillates, else pi/omega_0 (the undamped half period)."""
    t_c = collision_time_s(stiffness_n_m, damping_n_s_m, effective_mass_kg)
    return t_c if math.isfinite(t_c) else math.pi / math.sqrt(stiffness_n_m / effective_mass_kg)


# -- the linear one-step map ---------------------------------------------------------------
def step_matrix(inv_mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
                dt_s: float) -> np.ndarray:
    """One Verlet step on the state (x_n, dt v_{n-1/2}) of M x'' = -K x - C v (M diagonal).

    Scaling the velocity by dt keeps every entry O(1), so rigid-body modes (eigenvalue 1
    with a Jordan block) stay within ~1e-8 of the unit circle in floating point.
    """
    n = len(inv_mass)
    a = dt_s * dt_s * inv_mass[:, None] * stiffness  # dt^2 M^-1 K
    b = np.eye(n) - dt_s * inv_mass[:, None] * damping  # I - dt M^-1 C
    return np.block([[np.eye(n) - a, b], [-a, b]])


def spectral_radius(matrix: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def linear_stable_dt_s(inv_mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
                       rtol: float = 1e-6) -> float:
    """Largest dt with spectral radius <= 1 (+1e-6 for rigid modes), by bracketing and bisection."""
    lam_k = _max_eig(inv_mass, stiffness)
    lam_c = _max_eig(inv_mass, damping)
    if lam_k <= 0.0 and lam_c <= 0.0:
        return math.inf
    guess = 1.0 / math.sqrt(lam_k + lam_c * lam_c)  # below both 2/omega and 2 m/gamma

    def stable(dt: float) -> bool:
        return spectral_radius(step_matrix(inv_mass, stiffness, damping, dt)) <= 1.0 + 1e-6

    lo, hi = guess, guess
    while stable(hi):
        lo, hi = hi, 2.0 * hi
    while not stable(lo):
        hi, lo = lo, 0.5 * lo
    while hi - lo > rtol * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _max_eig(inv_mass: np.ndarray, matrix: np.ndarray) -> float:
    """Largest eigenvalue of M^-1 A for symmetric A >= 0 (via M^-1/2 A M^-1/2)."""
    s = np.sqrt(inv_mass)
    return float(np.max(np.linalg.eigvalsh(s[:, None] * matrix * s[None, :])))


# -- contact modes -------------------------------------------------------------------------
def _sphere(radius_m: float, density_kg_m3: float) -> tuple[float, float]:
    """(mass, moment of inertia) of a solid sphere."""
    m = 4.0 / 3.0 * math.pi * radius_m**3 * density_kg_m3
    return m, 0.4 * m * radius_m**2


def normal_mode(name: str, spring_k: float, damping: float, m_eff: float) -> ContactMode:
    """The normal spring-dashpot on the reduced mass (closed form)."""
    if spring_k <= 0.0:
        return ContactMode(name, 0.0, math.inf, 2.0 * m_eff / damping if damping > 0 else math.inf)
    omega = math.sqrt(spring_k / m_eff)
    zeta = damping / (2.0 * math.sqrt(spring_k * m_eff))
    return ContactMode(name, omega, zeta, verlet_damped_limit_s(omega, zeta))


def tangential_system(sliding: FrictionSpring, rolling: FrictionSpring, r_i: float,
                      r_j: float | None, density_kg_m3: float):
    """(1/M, K, C) of sliding + rolling along one tangent direction of a sticking contact.

    DOFs (x_i, x_j, theta_i, theta_j) (translation along t, spin about n x t); a wall is
    r_j = None (its DOFs removed). The sliding stretch is s = x_i - x_j - r_i th_i - r_j th_j
    and the rolling stretch q = d_eff (th_i - th_j), d_eff = 2 r_i r_j/(r_i + r_j) (2 r_i
    for a wall), exactly as the kernels advance them; K = k_t g g^T + k_r h h^T.
    """
    m_i, inertia_i = _sphere(r_i, density_kg_m3)
    if r_j is None:
        inv_mass = np.array([1.0 / m_i, 1.0 / inertia_i])
        g = np.array([1.0, -r_i])
        h = np.array([0.0, 2.0 * r_i])
    else:
        m_j, inertia_j = _sphere(r_j, density_kg_m3)
        d_eff = 2.0 * r_i * r_j / (r_i + r_j)
        inv_mass = np.array([1.0 / m_i, 1.0 / m_j, 1.0 / inertia_i, 1.0 / inertia_j])
        g = np.array([1.0, -1.0, -r_i, -r_j])
        h = np.array([0.0, 0.0, d_eff, -d_eff])
    k = np.zeros((len(g), len(g)))
    c = np.zeros_like(k)
    if sliding.active:
        k += sliding.stiffness_n_m * np.outer(g, g)
        c += sliding.damping_n_s_m * np.outer(g, g)
    if rolling.active:
        k += rolling.stiffness_n_m * np.outer(h, h)
        c += rolling.damping_n_s_m * np.outer(h, h)
    return inv_mass, k, c


def tangential_mode(name: str, law: ContactLaw, r_i: float, r_j: float | None,
                    density_kg_m3: float) -> ContactMode:
    """Sliding and rolling together: exact limit of the coupled linear contact."""
    inv_mass, k, c = tangential_system(law.sliding, law.rolling, r_i, r_j, density_kg_m3)
    s = np.sqrt(inv_mass)
    lam, vec = np.linalg.eigh(s[:, None] * k * s[None, :])
    omega = math.sqrt(max(lam[-1], 0.0))
    phi = vec[:, -1]  # top mode (mass-normalised); its Rayleigh damping ratio, for the record
    c_mode = float(phi @ (s[:, None] * c * s[None, :]) @ phi)
    zeta = c_mode / (2.0 * omega) if omega > 0 else math.inf
    return ContactMode(name, omega, zeta, linear_stable_dt_s(inv_mass, k, c))


def torsion_inertia_over_lever_sq(r_i: float, r_j: float | None, density_kg_m3: float) -> float:
    """I_eff / d_eff^2 of the torsion spring: torque d_eff F on the relative spin about n."""
    _, inertia_i = _sphere(r_i, density_kg_m3)
    if r_j is None:
        return inertia_i / (2.0 * r_i) ** 2
    _, inertia_j = _sphere(r_j, density_kg_m3)
    d_eff = 2.0 * r_i * r_j / (r_i + r_j)
    return 1.0 / (d_eff**2 * (1.0 / inertia_i + 1.0 / inertia_j))


def _contact_modes(prefix: str, law: ContactLaw, r_i: float, r_j: float | None,
                   density_kg_m3: float) -> list[ContactMode]:
    m_i, _ = _sphere(r_i, density_kg_m3)
    m_eff = m_i if r_j is None else pair_effective_mass_kg(m_i, _sphere(r_j, density_kg_m3)[0])
    modes = [normal_mode(f"{prefix} normal", law.normal_stiffness_n_m, law.normal_damping_n_s_m, m_eff)]
    if law.sliding.active or law.rolling.active:
        label = "+".join(n for n, s in (("sliding", law.sliding), ("rolling", law.rolling)) if s.active)
        modes.append(tangential_mode(f"{prefix} {label}", law, r_i, r_j, density_kg_m3))
    if law.torsion.active:
        t = law.torsion
        modes.append(normal_mode(f"{prefix} torsion", t.stiffness_n_m, t.damping_n_s_m,
                                 torsion_inertia_over_lever_sq(r_i, r_j, density_kg_m3)))
    return modes


# an unknown size distribution: assume partners up to this many times the smallest radius
UNKNOWN_SIZE_RATIO = 1e3


def contact_timing(
    law: ContactLaw,
    wall_law: ContactLaw | None,
    min_radius_m: float,
    density_kg_m3: float,
    has_walls: bool = True,
    max_radius_m: float | None = None,
) -> ContactTiming:
    """t_c, r and the stable dt of the stiffest particle-particle and particle-wall modes.

    t_c and r are those of the lightest contact (two smallest spheres, or the smallest on a
    wall). The stable dt also scans partners of the smallest sphere up to max_radius_m
    (unknown: up to UNKNOWN_SIZE_RATIO x): a small sphere against a big one spins against
    a nearly fixed partner, so its rolling/torsion modes are stiffer than two equal ones.
    """
    r = min_radius_m
    ratio = UNKNOWN_SIZE_RATIO if max_radius_m is None else max(1.0, max_radius_m / r)
    partners = np.unique(np.geomspace(1.0, ratio, 9 if ratio > 1.0 else 1)) * r
    m_min = _sphere(r, density_kg_m3)[0]
    stiffest: dict[int, ContactMode] = {}  # per kind (normal, tangential, torsion): worst partner
    for r_j in partners:
        tag = "particle-particle" if r_j == r else f"particle-particle (radius ratio {r_j / r:.3g})"
        for kind, mode in enumerate(_contact_modes(tag, law, r, float(r_j), density_kg_m3)):
            if kind not in stiffest or mode.dt_limit_s < stiffest[kind].dt_limit_s:
                stiffest[kind] = mode
    modes: list[ContactMode] = list(stiffest.values())
    contacts = [("particle-particle", law, 0.5 * m_min)]
    if has_walls:
        lw = wall_law or law
        modes.extend(_contact_modes("particle-wall", lw, r, None, density_kg_m3))
        contacts.append(("particle-wall", lw, m_min))
    best = None
    for name, lw, m_eff in contacts:
        kn, gn = lw.normal_stiffness_n_m, lw.normal_damping_n_s_m
        ref = reference_time_s(kn, gn, m_eff)
        if best is None or ref < best[3]:
            best = (name, collision_time_s(kn, gn, m_eff), restitution(kn, gn, m_eff), ref)
    assert best is not None
    return ContactTiming(
        collision_time_s=best[1], restitution=best[2], limiting_contact=best[0],
        reference_time_s=best[3], modes=tuple(modes),
    )


def hertz_mindlin_timing(law: hm.HertzMindlinLaw, wall_law: hm.HertzMindlinLaw | None, min_radius_m: float,
                         density_kg_m3: float, impact_speed_m_s: float, has_walls: bool = True,
                         max_radius_m: float | None = None) -> ContactTiming:
    """engine.timestep.contact_timing of the law linearised at its stiffest expected state:
    the largest overlap of an elastic impact at `impact_speed_m_s` of the two smallest grains
    (and of the smallest on a wall), where the tangent stiffness S_n = 2 E* sqrt(R* delta)
    peaks. Its collision_time_s is the Hertz contact duration of that impact (the linearised
    law's t_c is not a Hertz duration), restitution the law's e."""
    wl = wall_law or law
    impacts = {"particle-particle": (law, law.impact(min_radius_m, density_kg_m3, impact_speed_m_s))}
    if has_walls:
        impacts["particle-wall"] = (wl, wl.impact(min_radius_m, density_kg_m3, impact_speed_m_s, wall=True))
    base = contact_timing(impacts["particle-particle"][1].linearised,
                          impacts["particle-wall"][1].linearised if has_walls else None,
                          min_radius_m, density_kg_m3, has_walls=has_walls, max_radius_m=max_radius_m)
    name = min(impacts, key=lambda k: impacts[k][1].duration_s)
    interaction, impact = impacts[name]
    return ContactTiming(collision_time_s=impact.duration_s, restitution=interaction.restitution,
                         limiting_contact=name, reference_time_s=impact.duration_s, modes=base.modes)


#: the impact speed a Hertz law's time step is analysed at when the caller knows none, m/s:
#: a grain falling 0.2 m (sqrt(2 g h)), a column collapse's scale
DEFAULT_IMPACT_SPEED_M_S = 2.0


def law_timing(law, wall_law, min_radius_m: float, density_kg_m3: float, *, has_walls: bool = True,
               max_radius_m: float | None = None,
               impact_speed_m_s: float = DEFAULT_IMPACT_SPEED_M_S) -> ContactTiming:
    """The timing of any of engine.contact's laws: contact_timing for the linear law,
    hertz_mindlin_timing (at the impact speed) for Hertz-Mindlin."""
    if law.tag == "hertz_mindlin":
        return hertz_mindlin_timing(law, wall_law, min_radius_m, density_kg_m3, impact_speed_m_s,
                                    has_walls=has_walls, max_radius_m=max_radius_m)
    return contact_timing(law, wall_law, min_radius_m, density_kg_m3, has_walls=has_walls,
                          max_radius_m=max_radius_m)


class TimeStepTooLarge(ValueError):
    """A requested dt beyond the stability limit of the stiffest contact mode."""

    def __init__(self, dt_s: float, timing: ContactTiming, safety: float):
        mode = timing.limiting_mode
        self.dt_s = dt_s
        self.field: str | None = None  # the request field that set this dt, where the caller knows it
        self.max_dt_s = safety * mode.dt_limit_s
        self.limiting_mode = mode.name
        # an over-damped dashpot (zeta > 1) sets the limit: the fix is the damping, not the dt
        self.overdamped = mode.zeta > 1.0
        damped = (f"the {mode.name} contact is over-damped: its damping is {mode.zeta:.3g} x the "
                  "critical damping, so it does not rebound and its dashpot, not its spring, limits "
                  "the time step; give a damping below the critical one for a contact that rebounds. "
                  if self.overdamped else "")
        super().__init__(
            damped + f"dt_s={dt_s:.4g} s exceeds the stable limit of the {mode.name} contact "
            f"(omega={mode.omega_rad_s:.4g} rad/s, zeta={mode.zeta:.3g}): the largest allowed "
            f"dt is {self.max_dt_s:.4g} s ({safety:g} x the single-contact limit "
            f"{mode.dt_limit_s:.4g} s, = {self.max_dt_s / timing.reference_time_s:.3g} x the "
            f"reference time {timing.reference_time_s:.4g} s)"
        )


# A dense packing's highest mode is stiffer than one contact (several springs act on one
# particle; for Z contacts the Gershgorin bound gives omega_max <= sqrt(Z) omega_pair).
# Measured (docs/stability.md, benchmarks/bench_stability.py --packing): a settled 3D
# packing of 300 spheres (~5 contacts each) is bounded up to 0.5 x the pair limit
# undamped and frictionless, unstable at 0.6; with the seed's damping and friction bounded
# up to 0.7, unstable at 0.75-0.8. 0.4 keeps a 1.25x margin below the worst measured case.
PACKING_SAFETY = 0.4


def check_time_step(dt_s: float, timing: ContactTiming, safety: float = PACKING_SAFETY) -> None:
    """Refuse a dt that would blow up; see docs/stability.md for the safety factor."""
    if not dt_s > 0.0 or dt_s > safety * timing.stable_dt_s:
        raise TimeStepTooLarge(dt_s, timing, safety)
