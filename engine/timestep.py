"""Contact time and the stable time step of velocity Verlet for the stiffest contact.

Each spring of a contact (normal, sliding, rolling, torsion) is a damped oscillator with
its own effective inertia. For velocity Verlet with the dashpot evaluated at the
half-step velocity, a damped oscillator x'' + 2 zeta omega x' + omega^2 x = 0 is stable
for omega dt < 2 (sqrt(1 + zeta^2) - zeta); zeta = 0 gives the familiar omega dt < 2 and
zeta -> inf gives dt < 2 m_eff / gamma (docs/stability.md has the derivation and tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .contact_law import ContactLaw, collision_time_s, restitution


@dataclass(frozen=True)
class ContactMode:
    """One spring of one contact type, reduced to an oscillator."""

    name: str  # e.g. "particle-particle normal"
    omega_rad_s: float
    zeta: float
    dt_limit_s: float


@dataclass(frozen=True)
class ContactTiming:
    """What the time step is derived from."""

    collision_time_s: float  # of the lightest contact; inf if over-damped
    restitution: float
    limiting_contact: str  # "particle-particle" or "particle-wall"
    reference_time_s: float  # t_c, or the undamped half period pi/omega when over-damped
    modes: tuple[ContactMode, ...]

    @property
    def stable_dt_s(self) -> float:
        return min(m.dt_limit_s for m in self.modes)

    @property
    def limiting_mode(self) -> ContactMode:
        return min(self.modes, key=lambda m: m.dt_limit_s)


def verlet_damped_limit_s(omega_rad_s: float, zeta: float) -> float:
    """Largest stable dt of velocity Verlet on a damped oscillator: 2(sqrt(1+z^2)-z)/omega."""
    if omega_rad_s <= 0.0:
        return math.inf
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega_rad_s


def _mode(name: str, stiffness: float, damping: float, inertia: float) -> ContactMode:
    """A spring k and dashpot gamma acting on a generalised inertia (mass or I/d^2)."""
    omega = math.sqrt(stiffness / inertia) if stiffness > 0 else 0.0
    zeta = damping / (2.0 * math.sqrt(stiffness * inertia)) if stiffness > 0 else math.inf
    if stiffness > 0:
        limit = verlet_damped_limit_s(omega, zeta)
    else:  # a pure dashpot: explicit Euler-like limit dt < 2 m / gamma
        limit = 2.0 * inertia / damping if damping > 0 else math.inf
    return ContactMode(name, omega, zeta, limit)


def _friction_modes(prefix: str, law: ContactLaw, m_eff: float) -> list[ContactMode]:
    """Sliding, rolling and torsion springs reduced to oscillators.

    The sliding spring moves the contact point, whose reduced mass for solid spheres
    (translation plus rotation) is (2/7) m_eff. Rolling and torsion springs act through
    the lever d_eff on the relative rotation: their inertia is I_eff / d_eff^2.
    """
    modes = []
    if law.sliding.active:
        s = law.sliding
        modes.append(_mode(f"{prefix} sliding", s.stiffness_n_m, s.damping_n_s_m, 2.0 / 7.0 * m_eff))
    for label, spring in (("rolling", law.rolling), ("torsion", law.torsion)):
        if spring.active:
            modes.append(_mode(f"{prefix} {label}", spring.stiffness_n_m, spring.damping_n_s_m,
                               _rotational_inertia_over_lever_sq(m_eff, prefix)))
    return modes


def _rotational_inertia_over_lever_sq(m_eff: float, prefix: str) -> float:
    """I_eff / d_eff^2 for the rolling/torsion spring (torque = d_eff * force).

    Pair of equal spheres (radius r): I_eff = I/2 = m r^2/5 = (2/5) m_eff r^2, d_eff = r,
    so I_eff/d_eff^2 = (2/5) m_eff. Wall (radius r): I = (2/5) m r^2, d_eff = 2r, so
    I/d_eff^2 = m/10 = m_eff/10.
    """
    return 0.4 * m_eff if prefix == "particle-particle" else 0.1 * m_eff


def contact_timing(
    law: ContactLaw,
    wall_law: ContactLaw | None,
    min_radius_m: float,
    density_kg_m3: float,
    has_walls: bool = True,
) -> ContactTiming:
    """t_c, r and the stable dt of the lightest particle-particle and particle-wall contacts."""
    m_min = 4.0 / 3.0 * math.pi * min_radius_m**3 * density_kg_m3
    contacts = [("particle-particle", law, 0.5 * m_min)]
    if has_walls:
        contacts.append(("particle-wall", wall_law or law, m_min))
    modes: list[ContactMode] = []
    best = None
    for name, lw, m_eff in contacts:
        kn, gn = lw.normal_stiffness_n_m, lw.normal_damping_n_s_m
        modes.append(_mode(f"{name} normal", kn, gn, m_eff))
        modes.extend(_friction_modes(name, lw, m_eff))
        t_c = collision_time_s(kn, gn, m_eff)
        ref = t_c if math.isfinite(t_c) else math.pi / math.sqrt(kn / m_eff)
        if best is None or ref < best[3]:
            best = (name, t_c, restitution(kn, gn, m_eff), ref)
    assert best is not None
    return ContactTiming(
        collision_time_s=best[1], restitution=best[2], limiting_contact=best[0],
        reference_time_s=best[3], modes=tuple(modes),
    )


class TimeStepTooLarge(ValueError):
    """A requested dt beyond the stability limit of the stiffest contact mode."""

    def __init__(self, dt_s: float, timing: ContactTiming, safety: float):
        mode = timing.limiting_mode
        self.dt_s = dt_s
        self.max_dt_s = safety * mode.dt_limit_s
        self.limiting_mode = mode.name
        super().__init__(
            f"dt_s={dt_s:.4g} s exceeds the stable limit of the {mode.name} spring "
            f"(omega={mode.omega_rad_s:.4g} rad/s, zeta={mode.zeta:.3g}): the largest allowed "
            f"dt is {self.max_dt_s:.4g} s ({safety:g} x the single-contact limit "
            f"{mode.dt_limit_s:.4g} s)"
        )


# A dense packing's highest mode is stiffer than one contact (several springs in series
# on one particle): keep dt below this fraction of the single-contact limit.
PACKING_SAFETY = 0.5


def check_time_step(dt_s: float, timing: ContactTiming, safety: float = PACKING_SAFETY) -> None:
    """Refuse a dt that would blow up; see docs/stability.md for the safety factor."""
    if not dt_s > 0.0 or dt_s > safety * timing.stable_dt_s:
        raise TimeStepTooLarge(dt_s, timing, safety)
