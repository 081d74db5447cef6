"""The scene: channel geometry, material, particle size distribution, contact law, gravity.

Coordinates as in docs/architecture.md: x across the width, y along the channel from the
back wall (y = 0) to the end wall (y = length_m), the gate at y = reservoir_length_m, z up.
Cross-field checks that only need the scene (gate inside the channel, grains fit the
reservoir, the settled column fits under the lid) run here, before anything is queued.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Any, ClassVar, Literal, Union

import numpy as np

from pydantic import (ConfigDict, Field, SerializerFunctionWrapHandler, StringConstraints, ValidationError,
                      ValidatorFunctionWrapHandler, field_validator, model_serializer, model_validator)
from pydantic_core import InitErrorDetails, PydanticCustomError

from . import limits as L
from .base import RequestModel
from .errors import Problem, json_paths_of, raise_problems
from .psd_moments import (Basis, analytic_table, lognormal_cdf, lognormal_quantile_m, rosin_rammler_cdf,
                          rosin_rammler_quantile_m, sphere_volume_m3, table_number_moment)


class Channel(RequestModel):
    """The prismatic channel; the reservoir is the part behind the gate."""

    cross_field_rules = ("reservoir_length_m < length_m (the gate lies inside the channel)",)

    length_m: float = L.bounded(L.CHANNEL_LENGTH_M, "Channel length along y, back wall to end wall, m.")
    width_m: float = L.bounded(L.CHANNEL_WIDTH_M, "Channel width along x (between the side walls), m.")
    height_m: float = L.bounded(
        L.CHANNEL_HEIGHT_M, "Channel (side-wall) height along z, m; the channel is open at the top "
        "(no lid): a column estimated taller is refused, one that settles taller gets a warning.")
    reservoir_length_m: float = L.bounded(
        L.RESERVOIR_LENGTH_M,
        "Gate position along y: the reservoir spans 0..reservoir_length_m; must be below length_m, m.")

    @model_validator(mode="after")
    def _gate_inside_channel(self) -> Channel:
        if self.reservoir_length_m >= self.length_m:
            raise_problems("Channel", [Problem(
                ("reservoir_length_m",), "geometry",
                f"scene.channel.reservoir_length_m = {self.reservoir_length_m:g} m must be below "
                f"scene.channel.length_m = {self.length_m:g} m (the gate lies inside the channel)",
                self.reservoir_length_m)])
        return self


class Material(RequestModel):
    """Particle material. The service also takes `{"ref": "<material card id>", ...}` here
    (docs/service.md, "Material cards"): it fills the card's values in before validating and
    records the card in `card`, which the engine ignores."""

    density_kg_m3: float = L.bounded(L.DENSITY_KG_M3, "Particle (solid) density, kg/m^3.")
    card: "MaterialCardRecord | None" = Field(
        None, description="The material card this material came from, as it was when the request was "
        "submitted (written by the service for `ref`; informational: the engine reads only the scene's values).")

    @model_serializer(mode="wrap")
    def _card_only_when_set(self, handler: SerializerFunctionWrapHandler):  # noqa: ANN202 (the schema stays the model's)
        """No `card` key without a card, so a request without one dumps (and hashes) as before."""
        data = handler(self)
        if self.card is None:
            data.pop("card", None)
        return data


def _kind_required(schema: dict) -> None:
    """A PSD's `kind` is the union's tag: a request must name it (pydantic refuses a PSD
    without it), so the published schema says it is required, its default
    notwithstanding (the default serves Python code that builds one)."""
    schema["required"] = ["kind", *[name for name in schema.get("required", []) if name != "kind"]]


class MonodispersePsd(RequestModel):
    """Every particle has the same radius."""

    model_config = ConfigDict(**RequestModel.model_config, json_schema_extra=_kind_required)

    kind: Literal["monodisperse"] = "monodisperse"
    radius_m: float = L.bounded(L.RADIUS_M, "Particle radius, m.")

    @property
    def max_radius_m(self) -> float:
        return self.radius_m

    def number_moment(self, k: int) -> float:
        """E[r^k] over the number distribution, m^k."""
        return self.radius_m ** k


RadiusM = Annotated[float, Field(**L.RADIUS_M.bounds())]
Fraction = Annotated[float, Field(**L.CUMULATIVE_FRACTION.bounds())]


def _looks_percent(f: Any) -> bool:
    """A cumulative table in percent: numbers, non-decreasing, in 0..100, ending in 50..100
    (so a lone typo such as [0, 1.2], or a constant 2, keeps its per-entry error)."""
    if not isinstance(f, (list, tuple)) or len(f) < 2:
        return False
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in f):
        return False
    return (all(b >= a for a, b in zip(f, f[1:])) and f[0] >= 0.0 and 50.0 <= f[-1] <= 100.0)


class TablePsd(RequestModel):
    """Piecewise-linear cumulative distribution: `cumulative_fraction[i]` of the particles
    (by number or by mass, see `basis`) have a radius <= `radius_m[i]`; radii are sampled by
    inverse transform with linear interpolation between the points (the seed's Figure 2)."""

    cross_field_rules = ("radius_m and cumulative_fraction have the same length",
                         "radius_m is strictly increasing",
                         "cumulative_fraction is non-decreasing, starts below 1 (0, or what the finest sieve "
                         "passes) and ends at exactly 1")

    model_config = ConfigDict(**RequestModel.model_config, json_schema_extra=_kind_required)

    kind: Literal["table"] = "table"
    radius_m: list[RadiusM] = Field(
        description=f"Radii of the table points, strictly increasing, m. Each in {L.RADIUS_M.text()}; "
        f"{L.PSD_TABLE_POINTS.text()}.",
        min_length=int(L.PSD_TABLE_POINTS.low), max_length=int(L.PSD_TABLE_POINTS.high))
    cumulative_fraction: list[Fraction] = Field(
        description="Cumulative fraction at each radius, as fractions 0..1 (not percent: divide percent "
        "by 100), non-decreasing to exactly 1, same length as radius_m (dimensionless). The first entry "
        "is 0, or, for a sieve table, the fraction passing the finest sieve (below 1): that finer part is "
        "left out of the scene (no grains below radius_m[0]) and the rest is rescaled to 0..1, "
        "(F - F[0]) / (1 - F[0]), i.e. the grading of what the finest sieve retains; the result warns.",
        min_length=int(L.PSD_TABLE_POINTS.low), max_length=int(L.PSD_TABLE_POINTS.high))
    basis: Basis = Field(description='"number": fractions of the particle count; "mass": of the mass.')

    @model_validator(mode="wrap")
    @classmethod
    def _percent(cls, data: Any, handler: ValidatorFunctionWrapHandler) -> Any:
        """A table in percent (non-decreasing, every entry in 0..100, the last in 50..100) gets
        one error on the field that names the fix instead of one per entry above 1; the
        other fields' errors stay as they are."""
        try:
            return handler(data)
        except ValidationError as error:
            f = data.get("cumulative_fraction") if isinstance(data, dict) else None
            if not _looks_percent(f):
                raise
            above = [e for e in error.errors(include_url=False) if e["type"] == "less_than_equal"
                     and len(e["loc"]) == 2 and e["loc"][0] == "cumulative_fraction"]
            if not above:
                raise
            details = [InitErrorDetails(type=PydanticCustomError(
                "psd_table_percent", f"scene.particles.psd.cumulative_fraction is in fractions 0..1, but {len(above)} of "
                f"its {len(f)} entries are above 1 (up to {max(f):g}): these look like percent; divide every entry "
                "by 100", {"largest": max(f), "entries_above_1": len(above)}), loc=("cumulative_fraction",), input=f)]
            details += [InitErrorDetails(type=PydanticCustomError(e["type"], e["msg"], e.get("ctx")), loc=e["loc"],
                                         input=e["input"]) for e in error.errors(include_url=False) if e not in above]
            raise ValidationError.from_exception_data(error.title, details) from None

    @model_validator(mode="after")
    def _monotone(self) -> TablePsd:
        r, f = self.radius_m, self.cumulative_fraction
        where = "scene.particles.psd"
        problems: list[Problem] = []
        if len(r) != len(f):
            problems.append(Problem(
                ("cumulative_fraction",), "psd_table",
                f"{where}.cumulative_fraction has {len(f)} entries but {where}.radius_m has "
                f"{len(r)}; they must have the same length", f))
            raise_problems("TablePsd", problems)
        problems += [
            Problem(("radius_m", i), "psd_table",
                    f"{where}.radius_m must be strictly increasing: entry {i} ({r[i]:g} m) is not "
                    f"above entry {i - 1} ({r[i - 1]:g} m)", r[i])
            for i in range(1, len(r)) if r[i] <= r[i - 1]]
        problems += [
            Problem(("cumulative_fraction", i), "psd_table",
                    f"{where}.cumulative_fraction must be non-decreasing: entry {i} ({f[i]:g}) is "
                    f"below entry {i - 1} ({f[i - 1]:g})", f[i])
            for i in range(1, len(f)) if f[i] < f[i - 1]]
        if f[0] >= 1.0:
            problems.append(Problem(("cumulative_fraction", 0), "psd_table",
                                    f"{where}.cumulative_fraction must start below 1 (0, or the fraction "
                                    f"passing the finest sieve radius_m[0]), got {f[0]:g}: the whole material "
                                    "would lie below the table", f[0]))
        if f[-1] != 1.0:
            problems.append(Problem(("cumulative_fraction", len(f) - 1), "psd_table",
                                    f"{where}.cumulative_fraction must end at exactly 1, got {f[-1]:g}",
                                    f[-1]))
        raise_problems("TablePsd", problems)
        return self

    @property
    def max_radius_m(self) -> float:
        return self.radius_m[-1]

    @property
    def below_finest_fraction(self) -> float:
        """The fraction passing the finest sieve (cumulative_fraction[0]): left out of the scene."""
        return self.cumulative_fraction[0]

    def number_moment(self, k: int) -> float:
        """E[r^k] over the number distribution (of what the engine samples: the part below
        the finest sieve left out), m^k."""
        return table_number_moment(self.radius_m, self.cumulative_fraction, self.basis, k)


@functools.lru_cache(maxsize=64)
def _analytic_psd_table(kind: str, size_m: float, spread: float, lower_fraction: float,
                        upper_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The table of a log-normal (size d50, spread sigma_g) or Rosin-Rammler (d63, n) PSD."""
    if kind == "lognormal":
        def cdf(d: float) -> float:
            return lognormal_cdf(d, size_m, spread)
        low, high = (lognormal_quantile_m(size_m, spread, f) for f in (lower_fraction, upper_fraction))
    else:
        def cdf(d: float) -> float:
            return rosin_rammler_cdf(d, size_m, spread)
        low, high = (rosin_rammler_quantile_m(size_m, spread, f) for f in (lower_fraction, upper_fraction))
    radius_m, fraction = analytic_table(cdf, low, high, L.ANALYTIC_PSD_SEGMENTS)
    radius_m.setflags(write=False)
    fraction.setflags(write=False)
    return radius_m, fraction


class _AnalyticPsd(RequestModel):
    """What the log-normal and Rosin-Rammler PSDs share: basis, truncation, their table."""

    cross_field_rules = ("lower_fraction < upper_fraction",
                         f"the truncated diameters (the lower_fraction and upper_fraction quantiles) lie in "
                         f"{L.DIAMETER_M.text()}")

    model_config = ConfigDict(**RequestModel.model_config, json_schema_extra=_kind_required)

    basis: Basis = Field(description='"number": the distribution of the particle count; "mass": of the mass '
                         "(a sieve analysis gives d50 by mass). The truncation fractions are in this basis too.")
    lower_fraction: float = L.bounded(
        L.PSD_LOWER_FRACTION, "Truncation: the smallest diameter is the quantile of this cumulative "
        "fraction (dimensionless).", L.DEFAULT_PSD_LOWER_FRACTION)
    upper_fraction: float = L.bounded(
        L.PSD_UPPER_FRACTION, "Truncation: the largest diameter is the quantile of this cumulative "
        "fraction (dimensionless).", L.DEFAULT_PSD_UPPER_FRACTION)

    _size_field: ClassVar[str]

    def quantile_m(self, fraction: float) -> float:  # pragma: no cover (abstract)
        raise NotImplementedError

    @model_validator(mode="after")
    def _truncation(self) -> _AnalyticPsd:
        where = "scene.particles.psd"
        if self.lower_fraction >= self.upper_fraction:  # pragma: no cover (the two ranges do not overlap)
            raise_problems(type(self).__name__, [Problem(
                ("lower_fraction",), "psd_truncation",
                f"{where}.lower_fraction = {self.lower_fraction:g} must be below upper_fraction = "
                f"{self.upper_fraction:g}", self.lower_fraction)])
        problems = []
        low, high = self.quantile_m(self.lower_fraction), self.quantile_m(self.upper_fraction)
        if not (math.isfinite(low) and low >= L.DIAMETER_M.low):
            problems.append(Problem(
                ("lower_fraction",), "psd_truncation",
                f"{where}: the smallest diameter, the quantile of lower_fraction = {self.lower_fraction:g}, "
                f"is {low:.4g} m, below the smallest allowed {L.DIAMETER_M.low:g} m (diameters "
                f"{L.DIAMETER_M.text()}): raise lower_fraction or {self._size_field}", self.lower_fraction))
        if not (math.isfinite(high) and high <= L.DIAMETER_M.high):
            problems.append(Problem(
                ("upper_fraction",), "psd_truncation",
                f"{where}: the largest diameter, the quantile of upper_fraction = {self.upper_fraction:g}, "
                f"is {high:.4g} m, above the largest allowed {L.DIAMETER_M.high:g} m (diameters "
                f"{L.DIAMETER_M.text()}): lower upper_fraction or {self._size_field}", self.upper_fraction))
        raise_problems(type(self).__name__, problems)
        return self

    def _parameters(self) -> tuple[float, float]:  # pragma: no cover (abstract)
        raise NotImplementedError

    @property
    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """(radius_m, cumulative_fraction) of the table it is sampled as (psd_moments.analytic_table;
        the engine samples it as an engine.psd.TablePSD), read-only, computed once per distinct PSD."""
        return _analytic_psd_table(self.kind, *self._parameters(), self.lower_fraction, self.upper_fraction)

    @property
    def min_radius_m(self) -> float:
        return float(self.table[0][0])

    @property
    def max_radius_m(self) -> float:
        return float(self.table[0][-1])

    def number_moment(self, k: int) -> float:
        """E[r^k] over the number distribution of the truncated table, m^k."""
        radius_m, fraction = self.table
        return table_number_moment(radius_m, fraction, self.basis, k)


class LognormalPsd(_AnalyticPsd):
    """Log-normal diameters: ln d is normal with median ln d50_m and standard deviation
    ln sigma_g, by number or by mass (`basis`), truncated to the diameters between the
    lower_fraction and upper_fraction quantiles (1 % and 99 % by default) and renormalised.
    Sampled as a piecewise-linear table of 1024 segments evenly spaced in log d, within 4e-6
    of the analytic cumulative fraction (docs/contact-laws.md)."""

    kind: Literal["lognormal"] = "lognormal"
    d50_m: float = L.bounded(L.DIAMETER_M, "Median DIAMETER in `basis` (by mass: the sieve d50), m.")
    sigma_g: float = L.bounded(
        L.GEOMETRIC_STD_DEV, "Geometric standard deviation sigma_g = d84 / d50 (dimensionless, > 1).")

    _size_field: ClassVar[str] = "d50_m"

    def _parameters(self) -> tuple[float, float]:
        return self.d50_m, self.sigma_g

    def quantile_m(self, fraction: float) -> float:
        return lognormal_quantile_m(self.d50_m, self.sigma_g, fraction)


class RosinRammlerPsd(_AnalyticPsd):
    """Rosin-Rammler diameters: F(d) = 1 - exp(-(d / d63_m)^spread_n), by number or by mass
    (`basis`), truncated to the diameters between the lower_fraction and upper_fraction
    quantiles (1 % and 99 % by default) and renormalised. Sampled as a piecewise-linear table
    of 1024 segments evenly spaced in log d (docs/contact-laws.md)."""

    kind: Literal["rosin_rammler"] = "rosin_rammler"
    d63_m: float = L.bounded(
        L.DIAMETER_M, "Characteristic DIAMETER: 63.2 % (1 - 1/e) of `basis` is finer, m.")
    spread_n: float = L.bounded(
        L.ROSIN_RAMMLER_SPREAD, "Spread (uniformity) exponent n: larger is narrower (dimensionless).")

    _size_field: ClassVar[str] = "d63_m"

    def _parameters(self) -> tuple[float, float]:
        return self.d63_m, self.spread_n

    def quantile_m(self, fraction: float) -> float:
        return rosin_rammler_quantile_m(self.d63_m, self.spread_n, fraction)


PSD_KINDS = ("monodisperse", "table", "lognormal", "rosin_rammler")
Psd = Annotated[Union[MonodispersePsd, TablePsd, LognormalPsd, RosinRammlerPsd], Field(discriminator="kind")]


#: A PSD's errors at the request's own paths (the union's tag left out of `loc`).
psd_json_paths = json_paths_of(PSD_KINDS)


class Particles(RequestModel):
    """The particle size distribution and how many particles: exactly one of `count` and
    `total_mass_kg` (the latter keeps the mass of a monodisperse column when a
    polydisperse one replaces it, as the seed turns 500 spheres into 405)."""

    cross_field_rules = ("exactly one of count and total_mass_kg",)

    psd: Psd
    count: int | None = L.bounded(L.PARTICLE_COUNT, "Number of particles.", None)
    total_mass_kg: float | None = L.bounded(
        L.TOTAL_MASS_KG, "Total particle mass, kg; the count follows from the PSD's mean "
        f"particle mass and must lie in {L.PARTICLE_COUNT.text()}.", None)

    _json_paths = field_validator("psd", mode="wrap")(psd_json_paths)

    @model_validator(mode="after")
    def _count_or_mass(self) -> Particles:
        if self.count is not None and self.total_mass_kg is not None:
            raise_problems("Particles", [Problem(
                ("total_mass_kg",), "mutually_exclusive",
                "give exactly one of scene.particles.count and scene.particles.total_mass_kg, not both",
                self.total_mass_kg)])
        if self.count is None and self.total_mass_kg is None:
            raise_problems("Particles", [Problem(
                ("count",), "missing_one_of",
                "give exactly one of scene.particles.count and scene.particles.total_mass_kg")])
        return self

    def mean_particle_volume_m3(self) -> float:
        """Number-mean particle volume 4/3 pi E[r^3], m^3."""
        return sphere_volume_m3(self.psd.number_moment(3))

    def expected_count(self, density_kg_m3: float) -> float:
        """`count`, or the (unrounded) count that `total_mass_kg` implies."""
        if self.count is not None:
            return float(self.count)
        return self.total_mass_kg / (density_kg_m3 * self.mean_particle_volume_m3())

    def solid_volume_m3(self, density_kg_m3: float) -> float:
        """Expected total solid volume of the particles, m^3."""
        if self.total_mass_kg is not None:
            return self.total_mass_kg / density_kg_m3
        return self.count * self.mean_particle_volume_m3()


#: The three ways to give the normal law, by name: the fields each takes, in words.
NORMAL_FORMS: dict[str, tuple[str, str]] = {
    "stiffness_damping": ("stiffness_n_m", "damping_n_s_m"),
    "restitution_collision_time": ("restitution", "collision_time_s"),
    "restitution_stiffness": ("restitution", "stiffness_n_m"),
}
_NORMAL_FIELDS = ("stiffness_n_m", "damping_n_s_m", "restitution", "collision_time_s")
_NORMAL_FORMS_TEXT = ("{stiffness_n_m, damping_n_s_m} (the raw constants), {restitution, collision_time_s} "
                      "(e and t_c) or {restitution, stiffness_n_m} (e and k_n)")


def _one_normal_form(schema: dict) -> None:
    """The published schema says which pairs go together: exactly one of the three forms,
    each with its two fields and neither of the other two."""
    def given(name: str) -> dict:  # present and not null (null means absent, as everywhere)
        return {"required": [name], "properties": {name: {"type": "number"}}}

    schema["oneOf"] = [
        {"allOf": [given(name) for name in pair],
         "not": {"anyOf": [given(name) for name in _NORMAL_FIELDS if name not in pair]}}
        for pair in NORMAL_FORMS.values()]


class NormalContact(RequestModel):
    """Linear normal spring-dashpot (seed eq. 1b), given in exactly one of three forms:
    the raw constants {stiffness_n_m, damping_n_s_m}; or a designer's {restitution,
    collision_time_s} (MercuryDPM's setCollisionTimeAndRestitutionCoefficient) or
    {restitution, stiffness_n_m}, from which k_n and gamma_n are derived on ONE reference
    effective mass: two grains of the PSD's smallest radius, m_eff = m_min / 2, for
    particle-particle contacts, and the smallest grain itself, m_eff = m_min, for the wall
    law (k_n = m_eff (pi^2 + ln^2 e) / t_c^2, gamma_n = -2 m_eff ln e / t_c; Luding 2008).
    The given e and t_c are then exactly those of the lightest contact, the one the time
    step is a fraction of; heavier pairs collide longer and bounce more (result.json
    contact.derived lists them). docs/contact-laws.md."""

    cross_field_rules = (f"exactly one of {_NORMAL_FORMS_TEXT}",
                         "derived k_n and gamma_n lie in the ranges of stiffness_n_m and damping_n_s_m "
                         "(checked when the request is planned)")

    model_config = ConfigDict(**RequestModel.model_config, json_schema_extra=_one_normal_form)

    stiffness_n_m: float | None = L.bounded(
        L.STIFFNESS_N_M, "Normal spring stiffness k_n, N/m (with damping_n_s_m, or with restitution).", None)
    damping_n_s_m: float | None = L.bounded(
        L.DAMPING_N_S_M, "Normal dashpot coefficient gamma_n, N s/m (with stiffness_n_m).", None)
    restitution: float | None = L.bounded(
        L.RESTITUTION, "Normal coefficient of restitution e of the reference contact, rebound speed / "
        "impact speed (1: elastic, no dashpot), dimensionless (with collision_time_s or stiffness_n_m).", None)
    collision_time_s: float | None = L.bounded(
        L.COLLISION_TIME_S, "Collision time t_c of the reference contact, s (with restitution).", None)

    @property
    def form(self) -> str:
        """Which of NORMAL_FORMS this law is given in (a valid model is in exactly one)."""
        given = {name for name in _NORMAL_FIELDS if getattr(self, name) is not None}
        return next(name for name, pair in NORMAL_FORMS.items() if given == set(pair))

    @model_validator(mode="after")
    def _one_form(self) -> NormalContact:
        given = [name for name in _NORMAL_FIELDS if getattr(self, name) is not None]
        if any(set(given) == set(pair) for pair in NORMAL_FORMS.values()):
            return self
        # the form that shares most fields with what was given (ties: the order of NORMAL_FORMS)
        best = max(NORMAL_FORMS.values(), key=lambda pair: len(set(pair) & set(given)))
        extra = [name for name in given if name not in best]
        missing = [name for name in best if name not in given]
        got = "{" + ", ".join(given) + "}" if given else "none of them"
        problems = [Problem((name,), "normal_law_form",
                            f"normal.{name} does not go with normal.{' and normal.'.join(n for n in best if n in given)}: "
                            f"the normal law takes exactly one of {_NORMAL_FORMS_TEXT}; got {got}",
                            getattr(self, name)) for name in extra if set(best) & set(given)]
        if not problems:
            problems = [Problem((name,), "normal_law_form",
                                f"normal.{name} is missing: the normal law takes exactly one of "
                                f"{_NORMAL_FORMS_TEXT}; got {got}") for name in missing]
        raise_problems("NormalContact", problems)
        return self


class FrictionContact(RequestModel):
    """Spring with history, dashpot and Coulomb cap of one friction mode (sliding, rolling
    or torsion; seed eqs. 1c and 2)."""

    stiffness_n_m: float = L.bounded(L.STIFFNESS_N_M, "Spring stiffness (k_t, k_r or k_o), N/m.")
    damping_n_s_m: float = L.bounded(L.DAMPING_N_S_M, "Dashpot coefficient (gamma_t, gamma_r or gamma_o), N s/m.")
    friction: float = L.bounded(L.FRICTION, "Coulomb coefficient (mu_t, mu_r or mu_o), dimensionless.")


class ContactLaw(RequestModel):
    """Normal law plus the three friction modes; an omitted or null mode is switched off
    (and compiled out of the kernel)."""

    normal: NormalContact
    tangential: FrictionContact | None = Field(None, description="Sliding friction; null = off.")
    rolling: FrictionContact | None = Field(None, description="Rolling resistance; null = off.")
    torsion: FrictionContact | None = Field(None, description="Torsion resistance; null = off.")


class HertzMindlinWall(RequestModel):
    """The walls' material and the particle-wall interaction under Hertz-Mindlin; a field left
    out (or null) takes the particles' value (walls of the particles' own material)."""

    young_modulus_pa: float | None = L.bounded(L.YOUNG_MODULUS_PA, "Young's modulus E of the walls, Pa.", None)
    poisson_ratio: float | None = L.bounded(L.POISSON_RATIO, "Poisson's ratio nu of the walls.", None)
    restitution: float | None = L.bounded(
        L.RESTITUTION, "Particle-wall coefficient of restitution e (1: elastic, no dashpot).", None)
    sliding_friction: float | None = L.bounded(L.FRICTION, "Particle-wall sliding friction mu_s.", None)
    rolling_friction: float | None = L.bounded(
        L.FRICTION, "Particle-wall rolling friction mu_r of the constant directional torque (EDEM's type A); "
        "only with hertz_mindlin.rolling_friction.", None)


class HertzMindlin(RequestModel):
    """Hertz-Mindlin (no slip), the industrial default (EDEM, LIGGGHTS, LAMMPS hertz/material):
    the particles' material (E, nu), the particle-particle restitution and sliding friction,
    and in `wall` the walls' material and the particle-wall interaction. Normal
    F = 4/3 E* sqrt(R*) delta^3/2 with EDEM's dashpot (restitution e for every pair size and
    impact speed), tangential stiffness 8 G* sqrt(R* delta) capped at mu_s F_n; rolling either
    as `rolling_friction`, the constant directional torque -mu_r R* F_n (EDEM's type A, what
    published material tables give mu_r for), or as scene.contact.rolling (spring-dashpot-
    slider); torsion is scene.contact.torsion. docs/contact-laws.md."""

    young_modulus_pa: float = L.bounded(
        L.YOUNG_MODULUS_PA, "Young's modulus E of the particles' material, Pa (a DEM run commonly uses a reduced "
        "one: the time step shrinks as E^-1/2 and the run's cost grows with it).")
    poisson_ratio: float = L.bounded(L.POISSON_RATIO, "Poisson's ratio nu of the particles' material.")
    restitution: float = L.bounded(
        L.RESTITUTION, "Particle-particle coefficient of restitution e, rebound / impact speed (1: no dashpot).")
    sliding_friction: float = L.bounded(L.FRICTION, "Particle-particle sliding friction mu_s.")
    rolling_friction: float | None = L.bounded(
        L.FRICTION, "Particle-particle rolling friction mu_r of the constant directional torque "
        "tau = -mu_r R* |F_n| along the relative rolling spin (EDEM's type A, LIGGGHTS' cdt); null: "
        "none, or scene.contact.rolling's spring-dashpot-slider.", None)
    wall: HertzMindlinWall | None = Field(None, description="The walls' material and the particle-wall "
                                          "interaction; null: walls of the particles' material, the same e and mu_s.")
    impact_speed_m_s: float | None = L.bounded(
        L.IMPACT_SPEED_M_S, "The impact speed the time step is analysed at (the stiffest contact state), m/s; "
        "null: sqrt(2 g h) of a fall from the channel's height, which is also the least accepted (a grain of the "
        "scene reaches it).", None)


CONTACT_MODELS = ("linear", "hertz_mindlin")


class Contact(ContactLaw):
    """Particle-particle law; particle-wall contacts use the same law (as the seed does)
    unless `walls` gives them their own. `model` "hertz_mindlin" takes the law from
    `hertz_mindlin` (with rolling and torsion as here) instead of `normal` and `tangential`."""

    cross_field_rules = ('model "linear" (the default) takes normal (and tangential, walls); model '
                         '"hertz_mindlin" takes hertz_mindlin instead, with no normal, tangential or walls',)

    model: Literal["linear", "hertz_mindlin"] | None = Field(
        None, description='The contact law: "linear" spring-dashpot (normal, tangential, rolling, torsion; '
        'the seed\'s; null means it) or "hertz_mindlin" (hertz_mindlin, rolling, torsion).')
    normal: NormalContact | None = Field(None, description='The linear normal law (model "linear": required).')
    hertz_mindlin: HertzMindlin | None = Field(
        None, description='The Hertz-Mindlin law\'s materials and interactions (model "hertz_mindlin": required).')
    walls: ContactLaw | None = Field(
        None, description="Particle-wall law; null = walls use the particle-particle law.")

    @model_serializer(mode="wrap")
    def _law_only_when_set(self, handler: SerializerFunctionWrapHandler):  # noqa: ANN202 (the schema stays the model's)
        """No `model` or `hertz_mindlin` key in a linear law, so a request of before dumps (and
        hashes) as it did."""
        data = handler(self)
        if self.model is None:
            data.pop("model", None)
        if self.hertz_mindlin is None:
            data.pop("hertz_mindlin", None)
        return data

    @property
    def law_model(self) -> str:
        """"linear" or "hertz_mindlin" (model null: linear, as every request before it)."""
        return self.model or "linear"

    @model_validator(mode="after")
    def _model_fields(self) -> Contact:
        if self.law_model == "linear":
            problems = [Problem(("normal",), "missing", 'contact.normal is required with model "linear" (the '
                                'default); for Hertz-Mindlin give model "hertz_mindlin" and contact.hertz_mindlin')
                        ] if self.normal is None else []
            if self.hertz_mindlin is not None:
                problems.append(Problem(("hertz_mindlin",), "unused_parameter", 'contact.hertz_mindlin only goes '
                                        'with contact.model "hertz_mindlin"', None))
        else:
            problems = [] if self.hertz_mindlin is not None else [
                Problem(("hertz_mindlin",), "missing", 'contact.hertz_mindlin is required with model '
                        '"hertz_mindlin": young_modulus_pa, poisson_ratio, restitution, sliding_friction')]
            problems += [Problem((name,), "unused_parameter", f'contact.{name} does not go with model '
                                 f'"hertz_mindlin": {why}', None)
                         for name, why in (("normal", "its normal law is Hertz's, from contact.hertz_mindlin"),
                                           ("tangential", "its sliding is Mindlin's, with "
                                            "contact.hertz_mindlin.sliding_friction"),
                                           ("walls", "the walls' material and interaction are "
                                            "contact.hertz_mindlin.wall"))
                         if getattr(self, name) is not None]
            block = self.hertz_mindlin
            if block is not None:
                torque = block.rolling_friction is not None
                if torque and self.rolling is not None:
                    problems.append(Problem(("rolling",), "mutually_exclusive", "give rolling resistance once: as the constant "
                                            "torque contact.hertz_mindlin.rolling_friction or as the spring-dashpot-"
                                            "slider contact.rolling, not both", None))
                if not torque and block.wall is not None and block.wall.rolling_friction is not None:
                    problems.append(Problem(("hertz_mindlin", "wall", "rolling_friction"), "missing",
                                            "contact.hertz_mindlin.wall.rolling_friction needs "
                                            "contact.hertz_mindlin.rolling_friction (pairs and walls share one "
                                            "rolling model)", None))
        raise_problems("Contact", problems)
        return self


class MaterialCardContent(RequestModel):
    """What a material card holds: the values a request's `scene.material` (density),
    `scene.particles.psd` and `scene.contact` (with `walls`) take, validated by the same models."""

    density_kg_m3: float = L.bounded(L.DENSITY_KG_M3, "Particle (solid) density, kg/m^3.")
    psd: Psd | None = Field(None, description="The particle size distribution; fills scene.particles.psd "
                            "where a request gives none.")
    contact: Contact | None = Field(None, description="The contact law (walls included); fills scene.contact "
                                    "where a request gives none, block by block (model, normal, tangential, "
                                    "hertz_mindlin, rolling, torsion, walls; a request naming another model "
                                    "takes only rolling and torsion from the card).")

    _json_paths = field_validator("psd", mode="wrap")(psd_json_paths)


IntervalPath = Annotated[str, StringConstraints(min_length=1, max_length=100, pattern=r"^[a-z_][a-z0-9_]*(\.[a-z0-9_]+)*$")]
CardId = Annotated[str, StringConstraints(min_length=36, max_length=36,
                                          pattern=r"^[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}$")]
Interval = Annotated[list[float], Field(min_length=2, max_length=2)]


class MaterialProvenance(RequestModel):
    """Where a material card's values came from."""

    cross_field_rules = ("calibration_id only with source \"calibration\"",
                         "each interval is [lo, hi] with lo <= hi")

    source: Literal["manual", "calibration"] = Field(
        description='"manual": entered by hand; "calibration": estimated by a calibration (calibration_id).')
    calibration_id: CardId | None = Field(None, description="The calibration that estimated the values.")
    intervals: dict[IntervalPath, Interval] | None = Field(
        None, max_length=16, description="Credible (or stated) intervals of calibrated values: a dotted path "
        'of the card\'s content (e.g. "contact.tangential.friction") -> [lo, hi].')

    @model_validator(mode="after")
    def _consistent(self) -> MaterialProvenance:
        problems = []
        if self.calibration_id is not None and self.source != "calibration":
            problems.append(Problem(("calibration_id",), "unused_parameter",
                                    'provenance.calibration_id only goes with provenance.source "calibration"',
                                    self.calibration_id))
        problems += [Problem(("intervals", path), "interval", f"provenance.intervals[{path!r}] = [{lo:g}, {hi:g}]: "
                             "lo must be at most hi", [lo, hi])
                     for path, (lo, hi) in (self.intervals or {}).items() if lo > hi]
        raise_problems("MaterialProvenance", problems)
        return self


class MaterialCardRecord(RequestModel):
    """A material card as a request records it (`scene.material.card`): its id and name, its
    content and provenance as they were when the request was submitted."""

    id: CardId = Field(description="The card's id (GET /v1/materials/{material_id}, while it exists).")
    name: str = Field(min_length=1, max_length=100, description="The card's name.")
    content: MaterialCardContent
    provenance: MaterialProvenance


Material.model_rebuild()


def fall_speed_m_s(gravity_m_s2: float, height_m: float) -> float:
    """sqrt(2 g H) of a fall from the channel's height: no grain of the scene falls further
    (the least and the default speed a Hertz law's time step is analysed at)."""
    return math.sqrt(2.0 * gravity_m_s2 * height_m)


class Scene(RequestModel):
    """Everything that defines the physical system."""

    cross_field_rules = (
        "the largest particle diameter (2 x the PSD's largest radius) is below channel.width_m "
        "and channel.reservoir_length_m",
        "particles.total_mass_kg implies a particle count (mass / mean particle mass) within "
        f"{L.PARTICLE_COUNT.text()}",
        "the estimated settled column height, solid volume / "
        f"({L.PACKING_FRACTION_ESTIMATE} x channel.reservoir_length_m x channel.width_m), is at most "
        "channel.height_m",
        "contact.hertz_mindlin.impact_speed_m_s, where given, is at least sqrt(2 gravity_m_s2 "
        "channel.height_m), the speed of a fall from the channel's height",
    )

    channel: Channel
    material: Material
    particles: Particles
    contact: Contact
    gravity_m_s2: float = L.bounded(L.GRAVITY_M_S2, "Magnitude of gravity, along -z, m/s^2.")

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema, handler) -> dict:
        """The schema names `kind` too, as the value it accepts (the union's branches are
        told apart by it), though the model keeps no such field."""
        schema = super().__get_pydantic_json_schema__(core_schema, handler)
        target = handler.resolve_ref_schema(schema)
        target.setdefault("properties", {})["kind"] = {
            "anyOf": [{"const": "column_collapse", "type": "string"}, {"type": "null"}], "default": None,
            "description": 'The scene kind (api_schemas.scene_kinds): absent, null or "column_collapse" for this one.'}
        return schema

    @model_validator(mode="before")
    @classmethod
    def _column_kind(cls, data: Any) -> Any:
        """`kind: "column_collapse"` (api_schemas.scene_kinds) names this scene, and is left
        out of it: a column dumps as it did before scene kinds existed."""
        if isinstance(data, dict) and data.get("kind") in ("column_collapse", None) and "kind" in data:
            data = {k: v for k, v in data.items() if k != "kind"}
        return data

    @property
    def kind(self) -> None:
        """No kind of its own: the column collapse (api_schemas.scene_kinds.scene_kind_of)."""
        return None

    def fall_height_m(self) -> float:
        """The most a grain of the scene falls: the channel's height."""
        return self.channel.height_m

    def estimated_column_height_m(self) -> float:
        """Settled column height estimate V / (phi * reservoir_length * width), with V the
        expected solid volume and phi = PACKING_FRACTION_ESTIMATE, m."""
        area_m2 = self.channel.reservoir_length_m * self.channel.width_m
        return self.particles.solid_volume_m3(self.material.density_kg_m3) / (
            L.PACKING_FRACTION_ESTIMATE * area_m2)

    @model_validator(mode="after")
    def _fits(self) -> Scene:
        problems = self._grain_problems()
        if not problems:
            problems = self._column_problems()
        raise_problems("Scene", problems + self._impact_speed_problems())
        return self

    def _impact_speed_problems(self) -> list[Problem]:
        """A declared impact speed below the fall speed would give a Hertz time step that the
        scene's own impacts make unstable (the contact is stiffer the faster it is hit)."""
        block = self.contact.hertz_mindlin if self.contact.law_model == "hertz_mindlin" else None
        if block is None or block.impact_speed_m_s is None:
            return []
        least = fall_speed_m_s(self.gravity_m_s2, self.channel.height_m)
        if block.impact_speed_m_s >= least:
            return []
        return [Problem(("contact", "hertz_mindlin", "impact_speed_m_s"), "below_fall_speed",
                        f"contact.hertz_mindlin.impact_speed_m_s = {block.impact_speed_m_s:g} m/s is below "
                        f"{least:.4g} m/s, the speed of a fall from the channel's height sqrt(2 g H): a grain of "
                        "this scene reaches it, and the time step analysed at a lower speed is unstable for "
                        "its impacts; give at least that, or leave it out (the default is that speed)",
                        {"minimum_m_s": least})]

    def _grain_problems(self) -> list[Problem]:
        diameter_m = 2.0 * self.particles.psd.max_radius_m
        too_small = [f"scene.channel.{name} = {size_m:g} m"
                     for name, size_m in (("width_m", self.channel.width_m),
                                          ("reservoir_length_m", self.channel.reservoir_length_m))
                     if diameter_m >= size_m]
        if not too_small:
            return []
        loc: tuple[str | int, ...] = ("particles", "psd", "radius_m")
        source, value = "2 x scene.particles.psd.radius_m", self.particles.psd.max_radius_m
        if isinstance(self.particles.psd, TablePsd):
            loc += (len(self.particles.psd.radius_m) - 1,)
        elif isinstance(self.particles.psd, _AnalyticPsd):  # the largest diameter is this quantile
            loc = ("particles", "psd", "upper_fraction")
            source, value = ("the quantile of scene.particles.psd.upper_fraction = "
                             f"{self.particles.psd.upper_fraction:g}"), self.particles.psd.upper_fraction
        return [Problem(loc, "geometry",
                        f"the largest particle diameter {diameter_m:g} m ({source}) "
                        f"must be below {' and '.join(too_small)}", value)]

    def _column_problems(self) -> list[Problem]:
        given = "count" if self.particles.count is not None else "total_mass_kg"
        value = getattr(self.particles, given)
        count = self.particles.expected_count(self.material.density_kg_m3)
        if given == "total_mass_kg" and not L.PARTICLE_COUNT.contains(round(count)):
            return [Problem(
                ("particles", given), "particle_count",
                f"scene.particles.total_mass_kg = {value:g} kg implies {count:.4g} particles of this "
                f"PSD; allowed {L.PARTICLE_COUNT.text()}", value)]
        height_m = self.estimated_column_height_m()
        if height_m <= self.channel.height_m:
            return []
        allowed = value * self.channel.height_m / height_m
        allowed_text = f"{math.floor(allowed)}" if given == "count" else f"{allowed:.4g} kg"
        return [Problem(
            ("particles", given), "column_fit",
            f"the settled column would be about {height_m:.3g} m high (solid volume / "
            f"({L.PACKING_FRACTION_ESTIMATE} x reservoir_length_m x width_m)), above "
            f"scene.channel.height_m = {self.channel.height_m:g} m: scene.particles.{given} "
            f"must be at most about {allowed_text} for this reservoir",
            value, {"estimated_height_m": height_m, "max_allowed": allowed})]
