"""Studies (issue 5): one scene on a ladder of time steps, optionally several seeds each.

`StudyRequest` is a `SimulationRequest` (so any scene file is a valid study body) plus
the ladder `levels_dt_fraction_of_tc` and the seeds run at every level. The ladder
replaces `run.dt_fraction_of_tc`, so `run.dt_s` and `run.companion_run` are refused;
without `seeds` the study uses `run.seed` followed by `run.seeds`.

`StudyResult` is study.json and the API's study result: one row per level, coarse to
fine, with errors against the finest level, the seed spread, a Richardson-style estimate
of the finest level's remaining error, and which error dominates.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from . import limits as L
from .base import ResultModel
from .errors import Problem, raise_problems
from .request import SimulationRequest
from .run import SeedValue

LevelFraction = Annotated[float, Field(**L.DT_FRACTION_OF_TC.bounds())]


class StudyRequest(SimulationRequest):
    """Body of `POST /v1/studies` and of `runout study SCENE.json`."""

    cross_field_rules = (
        "levels_dt_fraction_of_tc are distinct",
        "no run.dt_s and no run.companion_run (the ladder sets dt; a study is its own error estimate)",
        "seeds or run.seeds, not both; seeds are distinct",
        "checked at submission: every level is admitted like a simulation, and the whole study's "
        "particle-steps stay within the service limit",
    )

    levels_dt_fraction_of_tc: list[LevelFraction] = Field(
        default_factory=lambda: list(L.DEFAULT_STUDY_LEVELS_DT_FRACTION_OF_TC),
        min_length=int(L.STUDY_LEVELS.low), max_length=int(L.STUDY_LEVELS.high),
        description="Time steps as fractions of t_c, distinct; each in "
        f"{L.DT_FRACTION_OF_TC.text()}; sorted coarse to fine on validation.")
    seeds: list[SeedValue] | None = Field(
        None, min_length=int(L.STUDY_SEEDS.low), max_length=int(L.STUDY_SEEDS.high),
        description="Seeds run at every level, distinct; default run.seed then run.seeds.")

    @field_validator("levels_dt_fraction_of_tc")
    @classmethod
    def _coarse_to_fine(cls, levels: list[float]) -> list[float]:
        return sorted(levels, reverse=True)

    @model_validator(mode="after")
    def _study_consistent(self) -> StudyRequest:
        problems: list[Problem] = []
        levels = self.levels_dt_fraction_of_tc
        problems += [Problem(("levels_dt_fraction_of_tc", i), "duplicate",
                             f"levels_dt_fraction_of_tc lists {levels[i]:g} twice", levels[i])
                     for i in range(1, len(levels)) if levels[i] == levels[i - 1]]
        if self.run.dt_s is not None:
            problems.append(Problem(("run", "dt_s"), "unused_parameter",
                                    "a study sets dt from levels_dt_fraction_of_tc; remove run.dt_s",
                                    self.run.dt_s))
        if self.run.companion_run:
            problems.append(Problem(("run", "companion_run"), "unused_parameter",
                                    "a study is its own error estimate; remove run.companion_run", True))
        if self.seeds is not None:
            if self.run.seeds:
                problems.append(Problem(("seeds",), "mutually_exclusive",
                                        "give the study's seeds either as seeds or as run.seeds, not both",
                                        self.seeds))
            problems += [Problem(("seeds", i), "duplicate", f"seeds[{i}] = {s} is listed twice", s)
                         for i, s in enumerate(self.seeds) if s in self.seeds[:i]]
        raise_problems("StudyRequest", problems)
        return self

    def study_seeds(self) -> list[int]:
        """The seeds run at every level."""
        return list(self.seeds) if self.seeds is not None else self.run.all_seeds


class LevelCosts(ResultModel):
    """A level's time step and its costs per run (one seed), mean over its seeds."""

    dt_fraction_of_tc: float = Field(gt=0.0)
    dt_s: float = Field(gt=0.0)
    steps: int = Field(ge=0)
    particle_steps: int = Field(ge=0)
    wall_time_s: float = Field(ge=0.0)
    seeds: list[int]


class StudyLevel(LevelCosts):
    """One level of the ladder. Costs are per run (one seed); values are means over the
    seeds; errors are |value - value at the finest level| (null on the finest level, whose
    remaining error is in `richardson`); spreads are the sample standard deviation over
    seeds (null with one seed). Peak columns are null when peaks were not requested."""

    runout_m: float
    runout_by_seed_m: list[float]
    stopped_at_s: float | None = Field(
        None, ge=0.0, description="When the runs ended (runout.stopped_at_s), mean over the seeds, s.")
    runout_error_m: float | None = Field(ge=0.0)
    runout_seed_spread_m: float | None = Field(ge=0.0)
    peak_vy_m_s: float | None = None
    peak_vy_error_m_s: float | None = Field(None, ge=0.0)
    peak_vy_seed_spread_m_s: float | None = Field(None, ge=0.0)
    peak_vz_m_s: float | None = None
    peak_vz_error_m_s: float | None = Field(None, ge=0.0)
    peak_vz_seed_spread_m_s: float | None = Field(None, ge=0.0)

    @model_validator(mode="after")
    def _one_value_per_seed(self) -> StudyLevel:
        if len(self.runout_by_seed_m) != len(self.seeds):
            raise ValueError("runout_by_seed_m needs one value per seed")
        return self


class RichardsonEstimate(ResultModel):
    """Remaining error of the finest level from the observed convergence order in dt.
    Null values with a note when the order cannot be observed (fewer than three levels,
    non-monotone convergence, differences below the seed spread)."""

    observed_order: float | None
    remaining_error: float | None = Field(ge=0.0, description="In the unit its key names.")
    extrapolated_value: float | None
    note: str | None = None


class RichardsonBlock(ResultModel):
    runout_m: RichardsonEstimate
    peak_vy_m_s: RichardsonEstimate | None = None
    peak_vz_m_s: RichardsonEstimate | None = None


class StopAtRestEffect(ResultModel):
    """What stopping at rest changed. One level run (stopped by run.rest) against the study's
    reference run: the same level, seed and scene with run.stop_at_rest false, to
    end_time_s. The two take the same steps up to the stop, so the differences are what the
    deposit did after the stop, free of seed noise; errors are absolute."""

    method: str = Field(min_length=1)
    dt_fraction_of_tc: float = Field(gt=0.0, description="The level of the pair (the coarsest: cheapest).")
    seed: int
    stop_reason: Literal["at_rest", "end_time"] | None = Field(None, description="Of the stopped run.")
    stopped_at_s: float | None = Field(None, ge=0.0, description="When the stopped run ended, s after release.")
    end_time_s: float | None = Field(None, ge=0.0, description="When the reference run ended, s after release.")
    collapse_steps_saved_fraction: float | None = Field(
        None, le=1.0, description="1 - collapse steps of the stopped run / those of the reference run.")
    runout_m: float = Field(ge=0.0, description="|L at the stop - L at end_time_s|, m.")
    front_m: float | None = Field(None, ge=0.0, description="The same for the connected front, m.")
    peak_vy_m_s: float | None = Field(None, ge=0.0)
    peak_vz_m_s: float | None = Field(None, ge=0.0)
    rest_criterion: dict | None = Field(None, description="The run.rest parameters the stop used.")


class StudyEstimates(ResultModel):
    """Error sources a study measures besides the dt ladder and the seeds."""

    stop_at_rest: StopAtRestEffect | None = None
    note: str | None = Field(None, description="Why an estimate is missing.")


class StudyResult(ResultModel):
    """study.json: the table, the Richardson block, which error dominates and (when the level
    runs stop at rest) what the stop changed."""

    schema_version: Literal[1] = 1
    levels: list[StudyLevel] = Field(min_length=1, description="Coarse to fine.")
    richardson: RichardsonBlock
    dominant_error: Literal["time_step", "seed"] | None = Field(
        description="Which error is larger at the finest level; null with one seed "
        "(no spread to compare with).")
    work_precision_plot: str | None = Field(None, description='File name, e.g. "work_precision.png".')
    estimates: StudyEstimates | None = None
    warnings: list[str] = Field(default_factory=list)

    @model_validator(mode="after")
    def _coarse_to_fine(self) -> StudyResult:
        fractions = [level.dt_fraction_of_tc for level in self.levels]
        if fractions != sorted(fractions, reverse=True) or len(set(fractions)) != len(fractions):
            raise ValueError("levels must be distinct and ordered coarse to fine")
        return self


class KindStudyValue(ResultModel):
    """One observable of a scene kind's block at one level: the seed mean, its error against
    the finest level (null there), the seed spread (null with one seed), each seed's value."""

    value: float
    error: float | None = Field(ge=0.0)
    seed_spread: float | None = Field(ge=0.0)
    by_seed: list[float]


class KindStudyLevel(LevelCosts):
    """One level of a scene kind's study: the costs per run, as the column's, and every
    numeric observable of the kind's block (by its flat name) that every seed reported."""

    stopped_at_s: float | None = Field(None, ge=0.0)
    observables: dict[str, KindStudyValue]


class KindStudyResult(ResultModel):
    """study.json of a bench-test or equipment scene: the ladder over its block's observables,
    a Richardson estimate for each, and which error dominates for the headline."""

    schema_version: Literal[1] = 1
    scene_kind: str
    block: str = Field(description="The result block the observables come from (heap, discharge, ...).")
    headline: str | None = Field(description="The observable `dominant_error` and the plot are about.")
    levels: list[KindStudyLevel] = Field(min_length=1, description="Coarse to fine.")
    richardson: dict[str, RichardsonEstimate]
    dominant_error: Literal["time_step", "seed"] | None
    work_precision_plot: str | None = None
    warnings: list[str] = Field(default_factory=list)
