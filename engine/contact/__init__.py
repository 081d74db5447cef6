"""Contact laws, one module per law, registered by a tag (the pattern of LAMMPS' GRANULAR
package: each law declares its parameters, derives its kernel constants once at set-up and
gives its normal, damping, tangential, rolling and twisting terms as small inline scalar
functions).

A law module holds two halves:
- the set-up, in Python: a frozen dataclass with a `tag`, the `constants()` vector the kernels
  read (everything derived once: restitution to damping, moduli to stiffness, 1/k), the
  friction modes it needs compiled in (`modes()`); its time-step analysis is a function of
  engine.timestep (law_timing dispatches on the tag);
- the kernel half, numba functions with inline="always" that the kernel variant calls through
  the module (engine/kernels/template/flags.py: `law`): `normal_force`, `sliding_constants`,
  `rolling_constants`, `torsion_constants`, `elastic_normal_force`, `normal_energy`. Pairs and
  walls call them through one function (template/forces.py `contact_terms`) and differ only in
  their geometry (effective radius and mass, the partner's velocity).

docs/architecture.md ("How to add a contact law") walks through adding one.
"""

from __future__ import annotations

from types import ModuleType

LAWS: dict[str, type] = {}


def register(cls: type) -> type:
    """Class decorator: the law's dataclass under its `tag`."""
    if cls.tag in LAWS:
        raise ValueError(f"contact law tag {cls.tag!r} registered twice")
    LAWS[cls.tag] = cls
    return cls


def law_module(tag: str) -> ModuleType:
    """The module whose kernel functions a variant of law `tag` calls."""
    import importlib

    if tag not in LAWS:
        raise KeyError(f"unknown contact law {tag!r}; known: {sorted(LAWS)}")
    return importlib.import_module(LAWS[tag].__module__)


# the laws register on import
from . import hertz_mindlin, linear  # noqa: E402,F401
