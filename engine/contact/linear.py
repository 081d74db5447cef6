"""The linear spring-dashpot law (tag "linear") with sliding, rolling and torsion friction.

Conventions follow MercuryDPM's LinearViscoelasticFrictionSpecies (Luding 2008), as
restated in shared/reference/contact-law.md. One formula per function. The set-up half
(ContactLaw, its formulas) and the kernel half (the inline functions at the end, which the
kernel variants call: engine/contact/__init__.py) of the law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import register
from .coulomb_spring import inverse, spring_constants


@dataclass(frozen=True)
class FrictionSpring:
    """Spring, dashpot and Coulomb cap of one friction mode (sliding, rolling or torsion)."""

    stiffness_n_m: float = 0.0
    damping_n_s_m: float = 0.0
    friction: float = 0.0

    @property
    def active(self) -> bool:
        """A mode with no cap or no spring and no dashpot exerts nothing: compile it out."""
        return self.friction > 0.0 and (self.stiffness_n_m > 0.0 or self.damping_n_s_m > 0.0)


OFF = FrictionSpring()


@register
@dataclass(frozen=True)
class ContactLaw:
    """Normal spring-dashpot plus the three friction modes of seed eqs. (1)-(2)."""

    tag = "linear"  # a class attribute, not a field

    normal_stiffness_n_m: float
    normal_damping_n_s_m: float = 0.0
    sliding: FrictionSpring = field(default=OFF)
    rolling: FrictionSpring = field(default=OFF)
    torsion: FrictionSpring = field(default=OFF)

    def as_array(self) -> np.ndarray:
        """Flat coefficient vector read by the kernels (order fixed by LAW_* indices)."""
        return np.array(
            [
                self.normal_stiffness_n_m, self.normal_damping_n_s_m,
                self.sliding.stiffness_n_m, self.sliding.damping_n_s_m, self.sliding.friction,
                self.rolling.stiffness_n_m, self.rolling.damping_n_s_m, self.rolling.friction,
                self.torsion.stiffness_n_m, self.torsion.damping_n_s_m, self.torsion.friction,
            ],
            dtype=np.float64,
        )


    def constants(self) -> np.ndarray:
        """The kernel's vector (indices KN ... IKO below): as_array() with each friction
        mode's 1/k after its cap, derived once here instead of in every force evaluation."""
        raw = self.as_array()
        return np.array([*raw[:5], inverse(raw[2]), *raw[5:8], inverse(raw[5]), *raw[8:11], inverse(raw[8])])

    def frictionless(self) -> "ContactLaw":
        """The normal law alone (a column settling without friction)."""
        return ContactLaw(self.normal_stiffness_n_m, self.normal_damping_n_s_m)

    def modes(self) -> dict[str, bool]:
        """The friction modes this law exerts (the others are compiled out)."""
        return {"sliding": self.sliding.active, "rolling": self.rolling.active, "torsion": self.torsion.active}


# Indices into ContactLaw.as_array() (the contract's raw constants) ...
LAW_KN, LAW_GN, LAW_KT, LAW_GT, LAW_MUT, LAW_KR, LAW_GR, LAW_MUR, LAW_KO, LAW_GO, LAW_MUO = range(11)
# ... and into ContactLaw.constants(), what the kernels read
KN, GN, KT, GT, MUT, IKT, KR, GR, MUR, IKR, KO, GO, MUO, IKO = range(14)


def seed_table1_law() -> ContactLaw:
    """Table 1 of the seed paper."""
    return ContactLaw(
        normal_stiffness_n_m=2.0e4,
        normal_damping_n_s_m=0.5,
        sliding=FrictionSpring(2.0e3, 0.1, 0.5),
        rolling=FrictionSpring(2.0e3, 0.1, 0.05),
        torsion=FrictionSpring(2.0e3, 0.1, 0.05),
    )


def sphere_mass_kg(radius_m, density_kg_m3):
    """m = 4/3 pi R^3 rho."""
    return 4.0 / 3.0 * math.pi * np.asarray(radius_m) ** 3 * density_kg_m3


def pair_effective_mass_kg(m_i_kg: float, m_j_kg: float) -> float:
    """m_eff = m_i m_j / (m_i + m_j); a wall (infinite mass) gives m_eff = m_i."""
    return m_i_kg * m_j_kg / (m_i_kg + m_j_kg)


def critical_damping_n_s_m(stiffness_n_m: float, effective_mass_kg: float) -> float:
    """gamma_crit = 2 sqrt(k m_eff): above it the contact has no oscillation (no t_c)."""
    return 2.0 * math.sqrt(stiffness_n_m * effective_mass_kg)


def damping_ratio(stiffness_n_m: float, damping_n_s_m: float, effective_mass_kg: float) -> float:
    """zeta = gamma / (2 sqrt(k m_eff))."""
    return damping_n_s_m / critical_damping_n_s_m(stiffness_n_m, effective_mass_kg)


def collision_time_s(stiffness_n_m: float, damping_n_s_m: float, effective_mass_kg: float) -> float:
    """t_c = pi / sqrt(k/m_eff - (gamma/(2 m_eff))^2) (Luding 2008 eq. 6); inf if over-damped."""
    omega_sq = stiffness_n_m / effective_mass_kg - (damping_n_s_m / (2.0 * effective_mass_kg)) ** 2
    return math.pi / math.sqrt(omega_sq) if omega_sq > 0.0 else math.inf


def restitution(stiffness_n_m: float, damping_n_s_m: float, effective_mass_kg: float) -> float:
    """r = exp(-gamma t_c / (2 m_eff)); 0 for an over-damped contact."""
    t_c = collision_time_s(stiffness_n_m, damping_n_s_m, effective_mass_kg)
    if math.isinf(t_c):
        return 0.0
    return math.exp(-damping_n_s_m * t_c / (2.0 * effective_mass_kg))


# --- the inverse: a law given as restitution and collision time (issue 26) ----------------
# The damping of a linear law fixes e only for one effective mass, so a law given as e is
# derived on ONE reference m_eff (MercuryDPM's convention); docs/contact-laws.md says which.


def stiffness_from_restitution_n_m(restitution_e: float, collision_time: float, effective_mass_kg: float) -> float:
    """k = m_eff (pi^2 + ln^2 e) / t_c^2 (Luding 2008 eq. 6 solved for k; MercuryDPM's
    setCollisionTimeAndRestitutionCoefficient with mass = 2 m_eff). Inverse of collision_time_s."""
    log_e = math.log(restitution_e)
    return effective_mass_kg * (math.pi**2 + log_e * log_e) / (collision_time * collision_time)


def damping_from_restitution_n_s_m(restitution_e: float, collision_time: float, effective_mass_kg: float) -> float:
    """gamma = -2 m_eff ln e / t_c (Luding 2008: r = exp(-gamma t_c / (2 m_eff)) solved for
    gamma); 0 for e = 1. Inverse of restitution at the given t_c."""
    return -2.0 * effective_mass_kg * math.log(restitution_e) / collision_time


def collision_time_from_stiffness_s(restitution_e: float, stiffness_n_m: float, effective_mass_kg: float) -> float:
    """t_c = sqrt(m_eff (pi^2 + ln^2 e) / k): the collision time at which k has restitution e
    (stiffness_from_restitution_n_m solved for t_c)."""
    log_e = math.log(restitution_e)
    return math.sqrt(effective_mass_kg * (math.pi**2 + log_e * log_e) / stiffness_n_m)


def damping_from_restitution_and_stiffness_n_s_m(restitution_e: float, stiffness_n_m: float,
                                                 effective_mass_kg: float) -> float:
    """gamma = -2 ln e sqrt(m_eff k / (pi^2 + ln^2 e)) (MercuryDPM's
    setStiffnessAndRestitutionCoefficient, mass = 2 m_eff): the dashpot that gives k restitution e."""
    t_c = collision_time_from_stiffness_s(restitution_e, stiffness_n_m, effective_mass_kg)
    return damping_from_restitution_n_s_m(restitution_e, t_c, effective_mass_kg)


def reference_effective_mass_kg(radius_m: float, density_kg_m3: float, wall: bool = False) -> float:
    """The one m_eff a law given as restitution is derived on: two grains of `radius_m` (the
    PSD's smallest), m_eff = m / 2, or that grain against a wall (infinite mass), m_eff = m.
    m = 4/3 pi r^3 rho exactly as engine.timestep computes it, so that the collision time of
    the derived law is the reference time the time step is a fraction of."""
    mass = 4.0 / 3.0 * math.pi * radius_m**3 * density_kg_m3
    return mass if wall else 0.5 * mass


def normal_law_constants(*, stiffness_n_m: float | None = None, damping_n_s_m: float | None = None,
                         restitution_e: float | None = None, collision_time: float | None = None,
                         effective_mass_kg: float | None = None) -> tuple[float, float]:
    """(k_n, gamma_n) of a normal law given as (k, gamma), (e, t_c) or (e, k); the raw
    constants are returned as they are (the same doubles), the others derived on
    `effective_mass_kg` (reference_effective_mass_kg)."""
    if restitution_e is None:
        if stiffness_n_m is None or damping_n_s_m is None:
            raise ValueError("give stiffness and damping, restitution and collision time, or restitution and stiffness")
        return stiffness_n_m, damping_n_s_m
    if effective_mass_kg is None or not effective_mass_kg > 0.0:
        raise ValueError(f"a law given as restitution needs a reference effective mass > 0, got {effective_mass_kg}")
    if collision_time is not None:
        return (stiffness_from_restitution_n_m(restitution_e, collision_time, effective_mass_kg),
                damping_from_restitution_n_s_m(restitution_e, collision_time, effective_mass_kg))
    if stiffness_n_m is None:
        raise ValueError("restitution needs a collision time or a stiffness")
    return stiffness_n_m, damping_from_restitution_and_stiffness_n_s_m(restitution_e, stiffness_n_m, effective_mass_kg)


# --- the kernel half: inline scalar functions the kernel variants call (engine.contact) ------
# Every law gives these with these signatures; c is the law's constants() vector, a the
# law's contact scale (0 here: a linear spring has none), r_eff and m_eff the contact's
# effective radius and mass (unused here: LLVM drops their loads).


@njit(inline="always", cache=True)
def contact_scale(c, delta, r_eff):
    """The scale the friction stiffnesses grow with: none for linear springs."""
    return 0.0


@njit(inline="always", cache=True)
def normal_force(c, delta, vn, r_eff, m_eff):
    """(f_n, a): f_n = k_n delta - gamma_n v_n (seed eq. 1; positive pushes apart)."""
    return c[KN] * delta - c[GN] * vn, 0.0


@njit(inline="always", cache=True)
def elastic_normal_force(c, delta, r_eff):
    """k_n delta: the normal force without its dashpot (the friction caps' static bound)."""
    return c[KN] * delta


@njit(inline="always", cache=True)
def normal_energy(c, delta, r_eff):
    """1/2 k_n delta^2."""
    return 0.5 * c[KN] * delta * delta


@njit(inline="always", cache=True)
def sliding_constants(c, a, m_eff):
    """(k_t, gamma_t, mu_s, 1/k_t) of the sliding spring."""
    return c[KT], c[GT], c[MUT], c[IKT]


@njit(inline="always", cache=True)
def rolling_constants(c, a, m_eff):
    """(k_r, gamma_r, mu_r, 1/k_r) of the rolling spring."""
    return spring_constants(c, KR)


@njit(inline="always", cache=True)
def torsion_constants(c, a, m_eff):
    """(k_o, gamma_o, mu_o, 1/k_o) of the torsion spring."""
    return spring_constants(c, KO)
