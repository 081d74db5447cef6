"""The linear spring-dashpot contact law with sliding, rolling and torsion friction.

Conventions follow MercuryDPM's LinearViscoelasticFrictionSpecies (Luding 2008), as
restated in shared/reference/contact-law.md. One formula per function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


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


@dataclass(frozen=True)
class ContactLaw:
    """Normal spring-dashpot plus the three friction modes of seed eqs. (1)-(2)."""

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


# Indices into ContactLaw.as_array(), shared with the kernel template.
LAW_KN, LAW_GN, LAW_KT, LAW_GT, LAW_MUT, LAW_KR, LAW_GR, LAW_MUR, LAW_KO, LAW_GO, LAW_MUO = range(11)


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
