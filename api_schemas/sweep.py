"""Sweeps (issue 12, section 1; every scene kind, issue 27): design charts of one scene over
one or two parameters.

`SweepRequest` is the body of `POST /v1/sweeps` and of `runout sweep SPEC.json`: a
simulation request (`scene`, of any scene.kind), one or two `parameters` (a dotted path of
any numeric field of that request, e.g. `"scene.contact.rolling.friction"` or
`"scene.hopper.outlet_diameter_m"`, or the derived `"aspect_ratio"`, with the values to run)
and the `seeds` run at every point. Every point (the product of the parameters' values) runs
once per seed, as an ordinary single-seed simulation.

`"aspect_ratio"` sets the particle count so that the settled column reaches its target a
(each point reports the a its runs reached); phi is the bulk solid fraction
(`packing_fraction`, default calibrated per settling.friction in
api_schemas.limits.SWEEP_PACKING_FRACTION), V_mean the PSD's number-mean particle volume
and 2 r_max the top layer above the bulk:

- the column collapse, a = H / L0 (H the column height at release, L0 the reservoir
  length): N = (a L0 - 2 r_max) phi W L0 / V_mean, W the channel width;
- the cylinder lift, a = H0 / R0 (H0 the fill's height in the tube, R0 its radius):
  N = (a R0 - 2 r_max) phi pi R0^2 / V_mean.

The other kinds have no aspect ratio (a silo's or a drum's fill is no column): a 422.

`SweepResult` is sweep.json. A column's points carry its run-out, peaks and front; for an
aspect-ratio sweep it has the fit of the normalised run-out (L - L0)/L0 = lambda a^alpha
with the standard errors of lambda and alpha. A bench-test kind's points (`SweepKindPoint`)
carry the seed mean and spread of every numeric field of the kind's block (heap, discharge,
drum) and the block of the point's first seed; a cylinder-lift aspect-ratio sweep fits
(R_inf - R0)/R0 = lambda a^alpha beside Lube et al. (2004).
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal, Union

from pydantic import ConfigDict, Discriminator, Field, Tag, ValidationError, model_validator

from . import limits as L
from .base import RequestModel, ResultModel
from .errors import Problem, raise_problems
from .metadata import Labels, Notify, top_level_only
from .paths import PathError, resolve_numeric, with_values
from .request import SimulationRequest
from .run import SeedValue
from .scene import Scene

ASPECT_RATIO = "aspect_ratio"
#: Paths a sweep never varies: the seeds are the sweep's own `seeds`.
RESERVED_PATHS = {"run.seed": "the seeds are the sweep's own `seeds`",
                  "run.seeds": "the seeds are the sweep's own `seeds`"}
#: Paths that set the particle count, which "aspect_ratio" sets itself.
COUNT_PATHS = ("scene.particles.count", "scene.particles.total_mass_kg")
#: Fields that are one or the other: a swept one replaces the other in the scene.
ONE_OF = {"run.dt_s": "run.dt_fraction_of_tc", "run.dt_fraction_of_tc": "run.dt_s",
          "scene.drum.speed_rpm": "scene.drum.froude_number", "scene.drum.froude_number": "scene.drum.speed_rpm"}
#: The scene kinds "aspect_ratio" has a meaning for (a = H / L0 of the column, H0 / R0 of the lift).
ASPECT_RATIO_KINDS = ("column_collapse", "cylinder_lift")


def count_for_aspect_ratio(scene: Scene, aspect_ratio: float, packing_fraction: float) -> int:
    """Particles that make a settled column of H = aspect_ratio x reservoir length:
    (a L0 - 2 r_max) phi W L0 / V_mean, at least 1 (see the module docstring)."""
    channel = scene.channel
    bulk_height_m = aspect_ratio * channel.reservoir_length_m - 2.0 * scene.particles.psd.max_radius_m
    volume_m3 = bulk_height_m * packing_fraction * channel.width_m * channel.reservoir_length_m
    return max(1, int(round(volume_m3 / scene.particles.mean_particle_volume_m3())))


def count_for_lift_aspect_ratio(scene, aspect_ratio: float, packing_fraction: float) -> int:
    """Particles that fill a cylinder_lift's tube of radius R0 to H0 = aspect_ratio x R0:
    (a R0 - 2 r_max) phi pi R0^2 / V_mean, at least 1 (see the module docstring)."""
    r0 = scene.cylinder.radius_m
    bulk_height_m = aspect_ratio * r0 - 2.0 * scene.particles.psd.max_radius_m
    volume_m3 = bulk_height_m * packing_fraction * math.pi * r0 * r0
    return max(1, int(round(volume_m3 / scene.particles.mean_particle_volume_m3())))


def count_for(scene, aspect_ratio: float, packing_fraction: float) -> int:
    """The particle count "aspect_ratio" sets for this scene's kind (ASPECT_RATIO_KINDS)."""
    if getattr(scene, "kind", None) == "cylinder_lift":
        return count_for_lift_aspect_ratio(scene, aspect_ratio, packing_fraction)
    return count_for_aspect_ratio(scene, aspect_ratio, packing_fraction)


class SweepParameter(RequestModel):
    """One axis of the sweep: a numeric field of `scene` (or "aspect_ratio") and its values."""

    path: str = Field(min_length=1, max_length=200, description=(
        'Dotted path of a numeric field of `scene` (a simulation request), e.g. '
        '"scene.contact.rolling.friction", "run.end_time_s" or "scene.hopper.outlet_diameter_m" (the '
        "fields of the scene's own kind); every block on the way must be present in the scene. Or "
        '"aspect_ratio": the particle count is set so that the settled column reaches a = H / reservoir '
        "length (column_collapse) or a = H0 / tube radius (cylinder_lift); the other kinds have none."))
    values: list[float] = Field(
        min_length=int(L.SWEEP_VALUES.low), max_length=int(L.SWEEP_VALUES.high),
        description="The values run, distinct, each in the field's own allowed range (an integer "
        f"field takes integers; aspect_ratio {L.ASPECT_RATIO.text()}); {L.SWEEP_VALUES.text()}.")


class SweepRequest(RequestModel):
    """Body of `POST /v1/sweeps` and of `runout sweep SPEC.json`."""

    cross_field_rules = (
        "parameters have distinct paths; each path names a numeric field of scene (present in it, of its "
        'own scene.kind) or is "aspect_ratio" (column_collapse and cylinder_lift only); run.seed and '
        "run.seeds cannot be swept",
        "each parameter's values are distinct and within that field's own allowed range",
        '"aspect_ratio" is not swept together with scene.particles.count or total_mass_kg; '
        'packing_fraction only with "aspect_ratio"',
        "scene has no run.seeds and no run.companion_run; seeds are distinct",
        "labels and notify are the sweep's own, at its top level: scene.labels and scene.notify are refused",
        "points (the product of the values' counts) x seeds stay within the allowed runs, and every "
        "point's scene is itself a valid request",
    )

    scene: SimulationRequest = Field(description="The simulation every point starts from. Its run.seeds "
                                     "and run.companion_run are refused (the sweep runs single seeds).")
    parameters: list[SweepParameter] = Field(
        min_length=int(L.SWEEP_PARAMETERS.low), max_length=int(L.SWEEP_PARAMETERS.high),
        description="One or two axes, distinct paths; the points are the product of their values.")
    seeds: list[SeedValue] | None = Field(
        None, min_length=int(L.SWEEP_SEEDS.low), max_length=int(L.SWEEP_SEEDS.high),
        description="Seeds run at every point, distinct; default scene.run.seed. Points x seeds "
        f"must stay within {L.SWEEP_RUNS.text()}.")
    packing_fraction: float | None = L.bounded(
        L.PACKING_FRACTION, "Only with aspect_ratio: the bulk solid fraction phi that turns a "
        "target a into a particle count; default by scene.run.settling.friction "
        f"({', '.join(f'{k}: {v}' for k, v in L.SWEEP_PACKING_FRACTION.items())}).", None)
    labels: Labels | None = Field(None, description="The sweep's labels; its point runs carry them too.")
    notify: Notify | None = Field(None, description="A webhook called once the sweep has ended (its point runs "
                                  "call none; service only, `runout sweep` ignores it).")

    @model_validator(mode="after")
    def _sweep_consistent(self) -> SweepRequest:
        problems = self._seed_problems()
        paths = [p.path for p in self.parameters]
        for i, parameter in enumerate(self.parameters):
            problems += self._parameter_problems(i, parameter, paths)
        if self.packing_fraction is not None and ASPECT_RATIO not in paths:
            problems.append(Problem(("packing_fraction",), "unused_parameter",
                                    'packing_fraction only applies to an "aspect_ratio" parameter',
                                    self.packing_fraction))
        runs = math.prod(len(p.values) for p in self.parameters) * len(self.sweep_seeds())
        if runs > L.SWEEP_RUNS.high:
            problems.append(Problem(("parameters",), "too_many_runs",
                                    f"{' x '.join(str(len(p.values)) for p in self.parameters)} points x "
                                    f"{len(self.sweep_seeds())} seeds = {runs} runs; allowed "
                                    f"{L.SWEEP_RUNS.text()}", runs, {"runs": runs, "limit": L.SWEEP_RUNS.high}))
        if not problems:
            problems = self._point_problems()
        raise_problems("SweepRequest", problems)
        return self

    def _seed_problems(self) -> list[Problem]:
        problems = []
        run = self.scene.run
        if run.seeds:
            problems.append(Problem(("scene", "run", "seeds"), "unused_parameter",
                                    "a sweep runs single seeds; give them as the sweep's seeds and "
                                    "remove scene.run.seeds", run.seeds))
        if run.companion_run:
            problems.append(Problem(("scene", "run", "companion_run"), "unused_parameter",
                                    "a sweep's runs have no companion run (the seed spread is their "
                                    "error bar); remove scene.run.companion_run", True))
        problems += [Problem(("seeds", i), "duplicate", f"seeds[{i}] = {s} is listed twice", s)
                     for i, s in enumerate(self.seeds or []) if s in self.seeds[:i]]
        return problems + top_level_only(self.scene, "sweep", "point runs")

    def _parameter_problems(self, i: int, parameter: SweepParameter, paths: list[str]) -> list[Problem]:
        """Unknown, non-numeric or reserved path; duplicate values; values outside the
        field's own range (or aspect_ratio's)."""
        at = ("parameters", i)
        path = parameter.path
        if path in paths[:i]:
            return [Problem(at + ("path",), "duplicate", f"parameters[{i}].path {path!r} is listed twice", path)]
        problems = [Problem(at + ("values", j), "duplicate",
                            f"parameters[{i}].values[{j}] = {v:g} is listed twice", v)
                    for j, v in enumerate(parameter.values) if v in parameter.values[:j]]
        if path == ASPECT_RATIO:
            kind = self.scene.scene_kind
            if kind not in ASPECT_RATIO_KINDS:
                return problems + [Problem(at + ("path",), "not_for_kind",
                                           f'parameters[{i}].path "aspect_ratio" means nothing for scene.kind = '
                                           f"{kind!r}: it is H / L0 of a column_collapse or H0 / R0 of a "
                                           "cylinder_lift; sweep scene.particles.count (or a field of the "
                                           "kind's own geometry) instead", path)]
            clash = [p for p in paths if p in COUNT_PATHS]
            if clash:
                problems.append(Problem(at + ("path",), "mutually_exclusive",
                                        f'"aspect_ratio" sets the particle count; it cannot be swept '
                                        f"together with {clash[0]}", path))
            check = lambda v: (None if L.ASPECT_RATIO.contains(v)  # noqa: E731
                               else f"aspect_ratio = {v:g} is outside its allowed range {L.ASPECT_RATIO.text()}")
        elif path in RESERVED_PATHS:
            return problems + [Problem(at + ("path",), "reserved_path",
                                       f"{path!r} cannot be swept: {RESERVED_PATHS[path]}", path)]
        else:
            try:
                check = resolve_numeric(self.scene, path).value_problem
            except PathError as exc:
                return problems + [Problem(at + ("path",), exc.kind, str(exc), path)]
        return problems + [Problem(at + ("values", j), "out_of_range", message, v)
                           for j, v in enumerate(parameter.values) if (message := check(v)) is not None]

    def _point_problems(self) -> list[Problem]:
        """Each value with the others at the scene's own (refused: named at that value),
        then every point of the product (a refused combination: named at the parameters)."""
        problems = []
        for i, parameter in enumerate(self.parameters):
            for j, value in enumerate(parameter.values):
                message = self._refusal({parameter.path: value})
                if message is not None:
                    problems.append(Problem(("parameters", i, "values", j), "scene_refused",
                                            f"the scene with {parameter.path} = {value:g} is refused: {message}",
                                            value))
        if problems or len(self.parameters) == 1:
            return problems
        for values in self.points():
            message = self._refusal(values)
            if message is not None:
                where = ", ".join(f"{k} = {v:g}" for k, v in values.items())
                return [Problem(("parameters",), "scene_refused", f"the scene with {where} is refused: {message}",
                                list(values.values()))]
        return []

    def _refusal(self, values: dict[str, float]) -> str | None:
        try:
            self.point_request(values)
        except ValidationError as exc:
            first = exc.errors(include_url=False)[0]
            return f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}"
        return None

    # --- the points ----------------------------------------------------------------------

    def sweep_seeds(self) -> list[int]:
        """The seeds run at every point."""
        return list(self.seeds) if self.seeds is not None else [self.scene.run.seed]

    def points(self) -> list[dict[str, float]]:
        """Every point, {path: value}; the first parameter varies slowest."""
        paths = [p.path for p in self.parameters]
        return [dict(zip(paths, combo)) for combo in itertools.product(*(p.values for p in self.parameters))]

    @property
    def aspect_ratio_swept(self) -> bool:
        return any(p.path == ASPECT_RATIO for p in self.parameters)

    def resolved_packing_fraction(self) -> float | None:
        """The phi an aspect-ratio sweep uses (None without one)."""
        if not self.aspect_ratio_swept:
            return None
        if self.packing_fraction is not None:
            return self.packing_fraction
        return L.SWEEP_PACKING_FRACTION[self.scene.run.settling.friction]

    def point_request(self, values: dict[str, float]) -> SimulationRequest:
        """The scene with these values (aspect_ratio as its particle count), validated."""
        fields = {path: value for path, value in values.items() if path != ASPECT_RATIO}
        integers = frozenset(p for p in fields if _integer(self.scene, p))
        body = with_values(self.scene.as_json(), fields, integers)
        for path in fields:  # one or the other (the time step, a drum's speed): the swept one replaces the scene's
            if path in ONE_OF:
                *parents, last = ONE_OF[path].split(".")
                node = body
                for part in parents:
                    node = node.get(part) or {}
                node.pop(last, None)
        if ASPECT_RATIO in values:
            scene = SimulationRequest.model_validate(body).scene
            count = count_for(scene, values[ASPECT_RATIO], self.resolved_packing_fraction())
            particles = body["scene"]["particles"]
            particles.pop("total_mass_kg", None)
            particles["count"] = count
        return SimulationRequest.model_validate(body)


def _integer(request: SimulationRequest, path: str) -> bool:
    try:
        return resolve_numeric(request, path).integer
    except PathError:
        return False


# --- sweep.json --------------------------------------------------------------------------


class SweepAxis(ResultModel):
    path: str = Field(description='The parameter\'s path (or "aspect_ratio").')
    values: list[float]


class SweepCost(ResultModel):
    """What a point's runs cost (sums over its seeds)."""

    runs: int = Field(ge=0)
    wall_time_s: float = Field(ge=0.0, description="Sum of the runs' wall times, s (kernel loading excluded).")
    particle_steps: int = Field(ge=0)


def _spread_field(unit: str):
    return Field(None, ge=0.0, description=f"Sample standard deviation over the seeds, {unit}; null with one seed.")


class SweepPoint(ResultModel):
    """One point of the sweep: its values, what its runs measured (means over the seeds, with
    the seed spread beside each), and what it cost. Peaks are null when a run has none."""

    index: int = Field(ge=0, description="Position in the product of the parameters' values "
                       "(the first parameter varies slowest).")
    values: dict[str, float] = Field(description="Path -> value of this point (aspect_ratio: the target).")
    seeds: list[int]
    particle_count: int = Field(ge=1, description="Particles of the point's runs (set by aspect_ratio when swept).")
    height_m: float = Field(gt=0.0, description="Measured column height H at release, mean over the seeds, m.")
    height_seed_spread_m: float | None = _spread_field("m")
    aspect_ratio: float = Field(gt=0.0, description="Measured a = H / reservoir length, mean over the seeds.")
    aspect_ratio_seed_spread: float | None = _spread_field("dimensionless")
    runout_m: float = Field(description="Run-out L (95 % of the mass, from the back wall), mean over the seeds, m.")
    runout_seed_spread_m: float | None = _spread_field("m")
    runout_by_seed_m: list[float]
    normalised_runout: float = Field(description="(L - L0) / L0, L0 the reservoir length, mean over the seeds.")
    normalised_runout_seed_spread: float | None = _spread_field("dimensionless")
    front_m: float | None = Field(None, description="Front of the connected mass, mean over the seeds, m.")
    front_seed_spread_m: float | None = _spread_field("m")
    toe_m: float | None = Field(None, description="The deposit's toe (result.json runout.toe_final_m: the first "
                                "empty bin after the deposit), mean over the seeds, m; null where a run has none.")
    toe_seed_spread_m: float | None = _spread_field("m")
    normalised_toe_runout: float | None = Field(None, description="(toe - L0) / L0, mean over the seeds: the run-out "
                                                "the channel experiments measure.")
    normalised_toe_runout_seed_spread: float | None = _spread_field("dimensionless")
    peak_vy_m_s: float | None = Field(None, description="Peak coarse-grained v_y, mean over the seeds, m/s.")
    peak_vy_seed_spread_m_s: float | None = _spread_field("m/s")
    peak_vz_m_s: float | None = Field(None, description="Peak coarse-grained v_z (negative: down), mean, m/s.")
    peak_vz_seed_spread_m_s: float | None = _spread_field("m/s")
    stopped_at_s: float | None = Field(None, ge=0.0, description="When the runs ended, mean over the seeds, s.")
    lube_2005_normalised_runout: float | None = Field(
        None, description="Lube et al. (2005, Phys. Rev. E 72, 041301) quasi-2D channel law at the measured a: "
        "1.2 a (a < 2.3), 1.9 a^(2/3) above; for comparison.")
    lajeunesse_normalised_runout: float | None = Field(
        None, description="Deprecated: the same number as lube_2005_normalised_runout, under its former "
        "attribution to Lajeunesse et al. (2005); kept for readers of older sweeps.")
    cost: SweepCost


def _point_kind(value: Any) -> str:
    """The points' tag: a bench-test kind's point has `observables`, the column's has not."""
    has = "observables" in value if isinstance(value, dict) else isinstance(value, SweepKindPoint)
    return "kind" if has else "column"


class SweepObservable(ResultModel):
    """One numeric field of the kind's block at a point, over the point's seeds."""

    mean: float | None = Field(description="Mean over the seeds; null when a seed's run has no value (a "
                               "heap with too few sectors for an angle, a silo whose flow could not be fitted).")
    seed_spread: float | None = _spread_field("in the field's unit")
    by_seed: list[float | None] = Field(description="Each seed's value, in the order of `seeds`.")


class SweepKindPoint(ResultModel):
    """One point of a bench-test kind's sweep (cylinder_lift, hopper_discharge, rotating_drum):
    its values, the seed mean and spread of every numeric field of the kind's block, and the
    block of its first seed's run, under the block's own name (`heap`, `discharge`, `drum`:
    as in that run's result.json)."""

    model_config = ConfigDict(extra="allow")  # the block of a kind added later, under its own name

    index: int = Field(ge=0, description="Position in the product of the parameters' values "
                       "(the first parameter varies slowest).")
    values: dict[str, float] = Field(description="Path -> value of this point (aspect_ratio: the target).")
    seeds: list[int]
    particle_count: int = Field(ge=1, description="Particles of the point's runs (fill.particle_count; set by "
                                "aspect_ratio when swept).")
    observables: dict[str, SweepObservable] = Field(description=(
        "Every numeric field of the kind's block (e.g. angle_of_repose_deg, mass_flow_kg_s, "
        "dynamic_angle_deg, torque_n_m), by name; a cylinder_lift's also has normalised_runout, "
        "(R_inf - R0) / R0 with R_inf its runout_radius_m and R0 the tube's radius, and normalised_edge, "
        "(R_edge - R0) / R0 with R_edge its edge_radius_m (the deposit's edge, as Lube et al. 2004 measure)."))
    stopped_at_s: float | None = Field(None, ge=0.0, description="When the runs ended, mean over the seeds, s.")
    particles_lost: int = Field(0, ge=0, description="Grains lost over the point's runs, all seeds together.")
    lube_normalised_runout: float | None = Field(
        None, description="cylinder_lift only: Lube et al. (2004)'s axisymmetric law at the measured a "
        "(1.24 a below 1.7, 1.6 a^(1/2) above), for comparison.")
    heap: dict[str, Any] | None = Field(None, description="cylinder_lift: the first seed's heap block.")
    discharge: dict[str, Any] | None = Field(None, description="hopper_discharge: the first seed's discharge block.")
    drum: dict[str, Any] | None = Field(None, description="rotating_drum: the first seed's drum block.")
    cost: SweepCost

    @model_validator(mode="after")
    def _extras_are_blocks(self) -> SweepKindPoint:
        for key, value in (self.model_extra or {}).items():
            if not isinstance(value, dict):
                raise ValueError(f"{key!r} is no field of a sweep point (only a kind's block may be added)")
        return self


AnySweepPoint = Annotated[Union[Annotated[SweepPoint, Tag("column")], Annotated[SweepKindPoint, Tag("kind")]],
                          Discriminator(_point_kind)]


class SweepFit(ResultModel):
    """(L - L0)/L0 = lambda a^alpha (the column) or (R_inf - R0)/R0 = lambda a^alpha (the
    cylinder lift) fitted to the points' seed means against their measured a."""

    model: str = Field(description="The fitted law.")
    at: dict[str, float] = Field(default_factory=dict, description="The other parameter's value in a "
                                 "two-parameter sweep (one fit per value); empty otherwise.")
    points: int = Field(ge=1)
    lambda_: float = Field(alias="lambda", serialization_alias="lambda", description="The prefactor lambda.")
    lambda_standard_error: float | None = Field(None, ge=0.0, description="Null when it cannot be estimated "
                                                "(two points or fewer: no degree of freedom).")
    alpha: float = Field(description="The exponent alpha.")
    alpha_standard_error: float | None = Field(None, ge=0.0)
    correlation: float | None = Field(None, ge=-1.0, le=1.0, description="Correlation of lambda and alpha.")
    reduced_chi_square: float | None = Field(None, ge=0.0, description="Of the weighted residuals; about 1 "
                                             "when the law fits within the seed noise.")
    weighted: bool = Field(description="Whether the points were weighted by their seed standard errors.")
    method: str = Field(description="How it was fitted.")

    model_config = {**ResultModel.model_config, "populate_by_name": True}


class SweepResult(ResultModel):
    """sweep.json: the points, the fit (aspect-ratio sweeps), the charts and warnings. A
    column sweep's has no scene_kind, block or headline (as before bench-test kinds could be
    swept); a kind's has all three, and its points are SweepKindPoint."""

    schema_version: Literal[1] = 1
    scene_kind: str | None = Field(None, description="The scene's kind (cylinder_lift, hopper_discharge, "
                                   "rotating_drum, ...); absent for the column collapse.")
    block: str | None = Field(None, description="The kind's block its points carry (heap, discharge, drum); "
                              "absent for the column collapse.")
    headline: str | None = Field(None, description="The kind's observable charted against the parameter "
                                 "(plots/<headline>.png): angle_of_repose_deg, mass_flow_kg_s, dynamic_angle_deg; "
                                 "absent for the column collapse.")
    parameters: list[SweepAxis]
    seeds: list[int]
    packing_fraction: float | None = Field(None, description="The phi an aspect-ratio sweep set its counts with.")
    points: list[AnySweepPoint] = Field(min_length=1)
    fit: SweepFit | None = Field(None, description="An aspect-ratio sweep of one parameter: the fit; "
                                 "null otherwise or with fewer than two points.")
    fits: list[SweepFit] = Field(default_factory=list, description="Every fit (one per value of the other "
                                 "parameter in a two-parameter aspect-ratio sweep).")
    toe_fit: SweepFit | None = Field(None, description="The same law fitted to the deposit's extent, what the "
                                     "experiments' law compares with: the channel's toe (points' "
                                     "normalised_toe_runout), a cylinder_lift's edge (observables.normalised_edge).")
    toe_fits: list[SweepFit] = Field(default_factory=list, description="Every toe fit, as `fits`.")
    reference: str | None = Field(None, description="The experimental law the fit is drawn against "
                                  "(Lube et al. 2005 for the column's channel, Lube et al. 2004 for the lift).")
    plots: list[str] = Field(default_factory=list, description='File names, e.g. "runout_m.png".')
    warnings: list[str] = Field(default_factory=list)
