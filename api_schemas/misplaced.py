"""Where an unknown field belongs: the names designers use for a material, said in the wrong
place (or in another tool's words), answered with the path that takes it.

A request is strict (an unknown field is refused), and "Extra inputs are not permitted" at
`scene.material.restitution` tells a newcomer nothing about where restitution goes. The
service's problem details and the CLI's error lines add this hint to such an error.
"""

from __future__ import annotations

_NORMAL = "scene.contact.normal"
_HERTZ = "scene.contact.hertz_mindlin"
_WITH_HERTZ = f'with scene.contact.model "hertz_mindlin" and {_HERTZ}.poisson_ratio; docs/contact-laws.md'

#: field name -> (the path that takes it, relative to a simulation request, or None; a note)
HOMES: dict[str, tuple[str | None, str]] = {
    "restitution": (f"{_NORMAL}.restitution", f"with {_NORMAL}.collision_time_s or {_NORMAL}.stiffness_n_m"),
    "coefficient_of_restitution": (f"{_NORMAL}.restitution", f"with {_NORMAL}.collision_time_s"),
    "restitution_coefficient": (f"{_NORMAL}.restitution", f"with {_NORMAL}.collision_time_s"),
    "collision_time_s": (f"{_NORMAL}.collision_time_s", f"with {_NORMAL}.restitution"),
    "contact_time_s": (f"{_NORMAL}.collision_time_s", f"with {_NORMAL}.restitution"),
    "youngs_modulus_pa": (f"{_HERTZ}.young_modulus_pa", _WITH_HERTZ),
    "young_modulus_pa": (f"{_HERTZ}.young_modulus_pa", _WITH_HERTZ),
    "youngs_modulus": (f"{_HERTZ}.young_modulus_pa", f"in Pa; {_WITH_HERTZ}"),
    "young_modulus": (f"{_HERTZ}.young_modulus_pa", f"in Pa; {_WITH_HERTZ}"),
    "shear_modulus_pa": (f"{_HERTZ}.young_modulus_pa", f"give E and nu, G = E / (2 (1 + nu)); {_WITH_HERTZ}"),
    "poisson_ratio": (f"{_HERTZ}.poisson_ratio", f'with scene.contact.model "hertz_mindlin" and '
                      f"{_HERTZ}.young_modulus_pa"),
    "poissons_ratio": (f"{_HERTZ}.poisson_ratio", f'with scene.contact.model "hertz_mindlin" and '
                       f"{_HERTZ}.young_modulus_pa"),
    "sliding_friction": ("scene.contact.tangential.friction", "the Coulomb coefficient mu_s of the linear law; "
                         f"{_HERTZ}.sliding_friction under Hertz-Mindlin"),
    "mu_s": ("scene.contact.tangential.friction", "the Coulomb coefficient of sliding"),
    "rolling_friction": ("scene.contact.rolling.friction", "the rolling coefficient mu_r of the rolling spring; "
                         f"{_HERTZ}.rolling_friction is EDEM's constant torque (type A) under Hertz-Mindlin"),
    "friction_coefficient": ("scene.contact.tangential.friction", "the Coulomb coefficient mu_s of sliding"),
    "mu_r": ("scene.contact.rolling.friction", "the rolling coefficient"),
    "density_kg_m3": ("scene.material.density_kg_m3", "the particle (solid) density"),
    "density": ("scene.material.density_kg_m3", "the particle (solid) density, kg/m^3"),
    "radius_m": ("scene.particles.psd.radius_m", 'with kind "monodisperse" or "table"'),
    "d50_m": ("scene.particles.psd.d50_m", 'with kind "lognormal"'),
}


def misplaced_hint(path: str) -> str | None:
    """The hint for an unknown field at `path` (dotted, e.g. "scene.material.restitution"),
    or None when its name is not one of HOMES or it already is where it belongs. Paths are
    relative to the request's simulation: a sweep's "scene.scene.material.restitution" is
    answered with "scene.scene.contact.normal.restitution"."""
    name = path.rsplit(".", 1)[-1]
    if name not in HOMES:
        return None
    home, note = HOMES[name]
    if home is None:
        return f"{name}: {note}"
    prefix = path[:path.rindex("scene.")] if "scene." in path else ""
    target = prefix + home
    if target == path:
        return None
    return f"{name} belongs in {target} ({note})"
