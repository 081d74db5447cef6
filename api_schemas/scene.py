"""The scene: channel geometry, material, particle size distribution, contact law, gravity.

Coordinates as in docs/architecture.md: x across the width, y along the channel from the
back wall (y = 0) to the end wall (y = length_m), the gate at y = reservoir_length_m, z up.
Cross-field checks that only need the scene (gate inside the channel, grains fit the
reservoir, the settled column fits under the lid) run here, before anything is queued.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import ConfigDict, Field, ValidationError, ValidatorFunctionWrapHandler, field_validator, model_validator

from . import limits as L
from .base import RequestModel
from .errors import Problem, raise_problems, without_union_tag
from .psd_moments import Basis, sphere_volume_m3, table_number_moment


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
    """Particle material."""

    density_kg_m3: float = L.bounded(L.DENSITY_KG_M3, "Particle (solid) density, kg/m^3.")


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


class TablePsd(RequestModel):
    """Piecewise-linear cumulative distribution: `cumulative_fraction[i]` of the particles
    (by number or by mass, see `basis`) have a radius <= `radius_m[i]`; radii are sampled by
    inverse transform with linear interpolation between the points (the seed's Figure 2)."""

    cross_field_rules = ("radius_m and cumulative_fraction have the same length",
                         "radius_m is strictly increasing",
                         "cumulative_fraction is non-decreasing, starts at exactly 0 and ends at exactly 1")

    model_config = ConfigDict(**RequestModel.model_config, json_schema_extra=_kind_required)

    kind: Literal["table"] = "table"
    radius_m: list[RadiusM] = Field(
        description=f"Radii of the table points, strictly increasing, m. Each in {L.RADIUS_M.text()}; "
        f"{L.PSD_TABLE_POINTS.text()}.",
        min_length=int(L.PSD_TABLE_POINTS.low), max_length=int(L.PSD_TABLE_POINTS.high))
    cumulative_fraction: list[Fraction] = Field(
        description="Cumulative fraction at each radius, non-decreasing from exactly 0 to "
        "exactly 1, same length as radius_m (dimensionless).",
        min_length=int(L.PSD_TABLE_POINTS.low), max_length=int(L.PSD_TABLE_POINTS.high))
    basis: Basis = Field(description='"number": fractions of the particle count; "mass": of the mass.')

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
        if f[0] != 0.0:
            problems.append(Problem(("cumulative_fraction", 0), "psd_table",
                                    f"{where}.cumulative_fraction must start at exactly 0, got {f[0]:g}",
                                    f[0]))
        if f[-1] != 1.0:
            problems.append(Problem(("cumulative_fraction", len(f) - 1), "psd_table",
                                    f"{where}.cumulative_fraction must end at exactly 1, got {f[-1]:g}",
                                    f[-1]))
        raise_problems("TablePsd", problems)
        return self

    @property
    def max_radius_m(self) -> float:
        return self.radius_m[-1]

    def number_moment(self, k: int) -> float:
        """E[r^k] over the number distribution, m^k."""
        return table_number_moment(self.radius_m, self.cumulative_fraction, self.basis, k)


Psd = Annotated[Union[MonodispersePsd, TablePsd], Field(discriminator="kind")]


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

    @field_validator("psd", mode="wrap")
    @classmethod
    def _json_paths(cls, value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
        try:
            return handler(value)
        except ValidationError as error:
            raise without_union_tag(error, {"monodisperse", "table"}) from None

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


class NormalContact(RequestModel):
    """Linear normal spring-dashpot (seed eq. 1b)."""

    stiffness_n_m: float = L.bounded(L.STIFFNESS_N_M, "Normal spring stiffness k_n, N/m.")
    damping_n_s_m: float = L.bounded(L.DAMPING_N_S_M, "Normal dashpot coefficient gamma_n, N s/m.")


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


class Contact(ContactLaw):
    """Particle-particle law; particle-wall contacts use the same law (as the seed does)
    unless `walls` gives them their own."""

    walls: ContactLaw | None = Field(
        None, description="Particle-wall law; null = walls use the particle-particle law.")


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
    )

    channel: Channel
    material: Material
    particles: Particles
    contact: Contact
    gravity_m_s2: float = L.bounded(L.GRAVITY_M_S2, "Magnitude of gravity, along -z, m/s^2.")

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
        raise_problems("Scene", problems)
        return self

    def _grain_problems(self) -> list[Problem]:
        diameter_m = 2.0 * self.particles.psd.max_radius_m
        too_small = [f"scene.channel.{name} = {size_m:g} m"
                     for name, size_m in (("width_m", self.channel.width_m),
                                          ("reservoir_length_m", self.channel.reservoir_length_m))
                     if diameter_m >= size_m]
        if not too_small:
            return []
        loc: tuple[str | int, ...] = ("particles", "psd", "radius_m")
        if isinstance(self.particles.psd, TablePsd):
            loc += (len(self.particles.psd.radius_m) - 1,)
        return [Problem(loc, "geometry",
                        f"the largest particle diameter {diameter_m:g} m (2 x scene.particles.psd.radius_m) "
                        f"must be below {' and '.join(too_small)}", self.particles.psd.max_radius_m)]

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
