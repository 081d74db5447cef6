"""The Hertz-Mindlin law (tag "hertz_mindlin"), the industrial default (EDEM's "Hertz-Mindlin
(no slip)", LIGGGHTS' hertz/history, LAMMPS' `hertz/material ... damping coeff_restitution
tangential mindlin`).

Per contact, with a = sqrt(R* delta) (the contact radius):
- normal: F = 4/3 E* a delta (= 4/3 E* sqrt(R*) delta^3/2) - g_n v_n, the dashpot
  g_n = -2 sqrt(5/6) beta sqrt(S_n m*), S_n = 2 E* a, beta = ln e / sqrt(ln^2 e + pi^2)
  (Tsuji et al. 1992's form with EDEM's coefficient; for the undamped-at-zero-overlap law
  written here, as in LAMMPS without `limit_damping`, the restitution is exactly e for
  every impact speed and pair size: engine/verification/analytic.py damped_hertz_impact);
- tangential (Mindlin no slip): S_t = 8 G* a on the accumulated tangential displacement,
  damping -2 sqrt(5/6) beta sqrt(S_t m*), capped at mu_s |F_n| (the shared Coulomb spring,
  engine/contact/coulomb_spring.py: the history is the displacement, LAMMPS' `mindlin`);
- rolling: the linear spring-dashpot-slider (Luding 2008) with constants as given, capped at
  mu_r |F_n|, or the constant directional torque (EDEM's type A, LIGGGHTS' cdt:
  tau = -mu_r R* |F_n| w_t/|w_t|, w_t the relative spin in the tangent plane, no history;
  engine/kernels/template/forces.py directional_rolling_torque), which most published
  material tables give mu_r for;
- twisting: the spring-dashpot-slider, capped at mu_o |F_n|.
E* = 1 / ((1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2), G* = 1 / ((2 - nu_1)/G_1 + (2 - nu_2)/G_2),
G = E / (2 (1 + nu)); R* and m* per contact (a wall: R* = R, m* = m). A wall is a material
of its own: its E and nu enter E* and G* of the particle-wall law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import register
from .coulomb_spring import inverse, spring_constants
from .linear import OFF, ContactLaw, FrictionSpring
from ..verification.analytic import hertz_elastic_impact

#: the largest Young's modulus accepted, Pa: above diamond (1.2e12); a real one is refused
#: for cost long before this (api_schemas and runout.plan say how)
MAX_YOUNG_MODULUS_PA = 1.2e12
#: 2 sqrt(5/6), the EDEM / LIGGGHTS factor of the dashpot
DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)


def shear_modulus_pa(young_pa: float, poisson: float) -> float:
    """G = E / (2 (1 + nu))."""
    return young_pa / (2.0 * (1.0 + poisson))


def effective_modulus_pa(young_1: float, poisson_1: float, young_2: float, poisson_2: float) -> float:
    """E* = 1 / ((1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2) (Johnson 1985)."""
    return 1.0 / ((1.0 - poisson_1**2) / young_1 + (1.0 - poisson_2**2) / young_2)


def effective_shear_modulus_pa(young_1: float, poisson_1: float, young_2: float, poisson_2: float) -> float:
    """G* = 1 / ((2 - nu_1)/G_1 + (2 - nu_2)/G_2) (Mindlin 1949, as EDEM and LIGGGHTS)."""
    g1, g2 = shear_modulus_pa(young_1, poisson_1), shear_modulus_pa(young_2, poisson_2)
    return 1.0 / ((2.0 - poisson_1) / g1 + (2.0 - poisson_2) / g2)


def damping_beta(restitution_e: float) -> float:
    """beta = ln e / sqrt(ln^2 e + pi^2); 0 for e = 1 (no damping)."""
    log_e = math.log(restitution_e)
    return log_e / math.sqrt(log_e * log_e + math.pi**2)


def rayleigh_time_s(radius_m: float, density_kg_m3: float, young_pa: float, poisson: float) -> float:
    """T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766): the time a Rayleigh wave takes to
    cross a grain (Li et al. 2005; the time-step reference of EDEM and LIGGGHTS)."""
    g = shear_modulus_pa(young_pa, poisson)
    return math.pi * radius_m * math.sqrt(density_kg_m3 / g) / (0.1631 * poisson + 0.8766)


@dataclass(frozen=True)
class HertzImpact:
    """An elastic impact under one law at one speed: what the time step and contact.derived
    are read off (engine.timestep.law_timing, runout.summary)."""

    effective_radius_m: float  # R*
    effective_mass_kg: float  # m*
    max_overlap_m: float  # (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)
    duration_s: float  # 2.868 (m*^2 / (R* E*^2 v))^(1/5)
    linearised: ContactLaw  # the law's tangent stiffnesses and dashpots at max_overlap_m


@register
@dataclass(frozen=True)
class HertzMindlinLaw:
    """One interaction (particle-particle or particle-wall) under Hertz-Mindlin."""

    tag = "hertz_mindlin"  # a class attribute, not a field

    effective_modulus_pa: float  # E*
    effective_shear_modulus_pa: float  # G*
    restitution: float  # e, 0 < e <= 1
    sliding_friction: float = 0.0  # mu_s
    rolling: FrictionSpring = field(default=OFF)
    torsion: FrictionSpring = field(default=OFF)
    rolling_torque_friction: float = 0.0  # mu_r of the constant directional torque (type A)

    def __post_init__(self):
        if self.rolling_torque_friction > 0.0 and self.rolling.active:
            raise ValueError("rolling is either the spring-dashpot-slider or the constant torque, not both")

    @classmethod
    def of_materials(cls, young_1_pa: float, poisson_1: float, young_2_pa: float, poisson_2: float, *,
                     restitution: float, sliding_friction: float, rolling: FrictionSpring = OFF,
                     torsion: FrictionSpring = OFF, rolling_torque_friction: float = 0.0) -> "HertzMindlinLaw":
        """The law between two materials (E, nu each), with the interaction's e and mu."""
        return cls(effective_modulus_pa(young_1_pa, poisson_1, young_2_pa, poisson_2),
                   effective_shear_modulus_pa(young_1_pa, poisson_1, young_2_pa, poisson_2),
                   restitution, sliding_friction, rolling, torsion, rolling_torque_friction)

    def constants(self) -> np.ndarray:
        """The kernel's vector (indices below): E*, G*, the dashpot factor
        -2 sqrt(5/6) beta (>= 0), mu_s, sqrt(2 E*) and sqrt(8 G*) (so that both dashpots take
        one sqrt(a m*) a contact), then the rolling and torsion springs with 1/k, then the
        constant torque's mu_r."""
        r, o = self.rolling, self.torsion
        e_star, g_star = self.effective_modulus_pa, self.effective_shear_modulus_pa
        return np.array([e_star, g_star, -DAMPING_FACTOR * damping_beta(self.restitution), self.sliding_friction,
                         math.sqrt(2.0 * e_star), math.sqrt(8.0 * g_star), r.stiffness_n_m, r.damping_n_s_m, r.friction, inverse(r.stiffness_n_m),
                         o.stiffness_n_m, o.damping_n_s_m, o.friction, inverse(o.stiffness_n_m),
                         self.rolling_torque_friction])

    def modes(self) -> dict[str, bool]:
        return {"sliding": self.sliding_friction > 0.0, "rolling": self.rolling.active,
                "torsion": self.torsion.active, "rolling_torque": self.rolling_torque_friction > 0.0}

    def frictionless(self) -> "HertzMindlinLaw":
        """The normal law alone (a column settling without friction)."""
        return HertzMindlinLaw(self.effective_modulus_pa, self.effective_shear_modulus_pa, self.restitution)

    def impact(self, radius_m: float, density_kg_m3: float, speed_m_s: float, wall: bool = False) -> HertzImpact:
        """The elastic impact at speed_m_s of two grains of radius_m (wall: one on a wall,
        R* = R, m* = m), Johnson's closed forms (engine.verification.analytic)."""
        m = 4.0 / 3.0 * math.pi * radius_m**3 * density_kg_m3
        r_star, m_star = (radius_m, m) if wall else (0.5 * radius_m, 0.5 * m)
        elastic = hertz_elastic_impact(self.effective_modulus_pa, r_star, m_star, speed_m_s)
        return HertzImpact(r_star, m_star, elastic["max_overlap_m"], elastic["contact_duration_s"],
                           self.equivalent_linear(r_star, m_star, elastic["max_overlap_m"]))

    def equivalent_linear(self, r_star_m: float, m_star_kg: float, overlap_m: float) -> ContactLaw:
        """The linear law with this law's tangent stiffnesses and dashpots at one overlap: what
        the time-step analysis of the linear law (engine.timestep) is run on."""
        a = math.sqrt(r_star_m * overlap_m)
        s_n, s_t = 2.0 * self.effective_modulus_pa * a, 8.0 * self.effective_shear_modulus_pa * a
        damp = -DAMPING_FACTOR * damping_beta(self.restitution)
        return ContactLaw(s_n, damp * math.sqrt(s_n * m_star_kg),
                          FrictionSpring(s_t, damp * math.sqrt(s_t * m_star_kg), self.sliding_friction),
                          self.rolling, self.torsion)


ES, GS, DAMP, MUT, SQ2E, SQ8G, KR, GR, MUR, IKR, KO, GO, MUO, IKO, MURT = range(15)


# --- the kernel half (engine/contact/__init__.py): the same functions as every law ---------


@njit(inline="always", cache=True)
def contact_scale(c, delta, r_eff):
    """a = sqrt(R* delta), the contact radius the stiffnesses grow with."""
    return math.sqrt(r_eff * delta)


@njit(inline="always", cache=True)
def normal_force(c, delta, vn, r_eff, m_eff):
    """(F_n, a): 4/3 E* a delta - g_n v_n, g_n = -2 sqrt(5/6) beta sqrt(2 E* a m*)."""
    a = math.sqrt(r_eff * delta)
    return 4.0 / 3.0 * c[ES] * a * delta - c[DAMP] * c[SQ2E] * math.sqrt(a * m_eff) * vn, a


@njit(inline="always", cache=True)
def elastic_normal_force(c, delta, r_eff):
    """4/3 E* sqrt(R* delta) delta."""
    return 4.0 / 3.0 * c[ES] * math.sqrt(r_eff * delta) * delta


@njit(inline="always", cache=True)
def normal_energy(c, delta, r_eff):
    """8/15 E* sqrt(R*) delta^5/2 (the integral of the elastic force)."""
    return 8.0 / 15.0 * c[ES] * math.sqrt(r_eff * delta) * delta * delta


@njit(inline="always", cache=True)
def sliding_constants(c, a, m_eff):
    """(S_t, g_t, mu_s, 1/S_t): S_t = 8 G* a, g_t = -2 sqrt(5/6) beta sqrt(S_t m*)."""
    k = 8.0 * c[GS] * a
    return k, c[DAMP] * c[SQ8G] * math.sqrt(a * m_eff), c[MUT], 1.0 / k  # sqrt(a m*): normal_force's


@njit(inline="always", cache=True)
def rolling_constants(c, a, m_eff):
    """(k_r, gamma_r, mu_r, 1/k_r): the spring-dashpot-slider as given."""
    return spring_constants(c, KR)


@njit(inline="always", cache=True)
def torsion_constants(c, a, m_eff):
    """(k_o, gamma_o, mu_o, 1/k_o) as given."""
    return spring_constants(c, KO)


@njit(inline="always", cache=True)
def rolling_torque_friction(c):
    """mu_r of the constant directional rolling torque (a law that offers that model)."""
    return c[MURT]
