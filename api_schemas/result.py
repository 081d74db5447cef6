"""`RunResult`: the tree of result.json (and of `GET /v1/simulations/{id}/result`).

The paths of issue 3 are the public contract; every other key is declared here too, and
unknown keys are refused, so that a writer and a reader can never silently disagree.
Layout (blocks present only when noted):

```
schema_version            1
column.*                  particle_count, total_mass_kg, height_m, aspect_ratio,
                          estimated_height_m, psd.{d10_m, ..., max_radius_m}
settling.*                criterion, kinetic_energy_ratio_threshold, kinetic_energy_ratio,
                          time_s, steps, converged
contact.*                 collision_time_s, restitution, limiting_contact, stable_dt_s, ...
numerics.*                dt_s, dt_fraction_of_tc, steps, settling_steps, collapse_steps,
                          max_overlap_ratio, max_energy_error_ratio, integrator
runout.*                  mass_fraction, final_m, time_s[], length_m[], front_m[],
                          furthest_m[], final_front_m, final_furthest_m
profiles.*    (outputs has "profiles")  definition, bin_width_m, y_m[], final_height_m[],
                          final_back_wall_height_m, final_slope_angle_deg
fields.*      ("fields" or "peaks")     grid actually used; stored says whether in result.h5
peaks.vy|vz.* ("peaks")   value_m_s, time_s, y_m, z_m
cost.*                    wall_time_s, particle_steps, particle_steps_per_s, compile_time_s, ...
accuracy.*                dt_fraction_of_tc, dt_s, seeds[], estimates.{runout_m,
                          peak_vy_m_s, peak_vz_m_s}.{method, absolute_error, samples, note}
warnings[]                human-readable warnings (settling not reached, large overlaps...)
```
Times in the series are since the gate opened (t = 0 at release).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .base import ResultModel


class PsdSummary(ResultModel):
    """Grading of the particles actually inserted. d*_m are DIAMETERS by mass (sieve
    convention), number_d*_m by count; uniformity_coefficient = d60_m / d10_m."""

    d10_m: float
    d50_m: float
    d60_m: float
    uniformity_coefficient: float
    number_d10_m: float
    number_d50_m: float
    number_d60_m: float
    number_mean_radius_m: float
    mass_mean_radius_m: float
    mean_volume_m3: float
    min_radius_m: float
    max_radius_m: float


class ColumnSummary(ResultModel):
    """The settled column at release. height_m is the top of the highest particle;
    aspect_ratio = height_m / reservoir length."""

    particle_count: int = Field(ge=1)
    total_mass_kg: float = Field(gt=0.0)
    height_m: float = Field(gt=0.0)
    aspect_ratio: float = Field(gt=0.0)
    estimated_height_m: float | None = Field(
        None, description="The request-time estimate V / (phi A), m, for comparison.")
    psd: PsdSummary


class SettlingSummary(ResultModel):
    """How the column was settled before release."""

    criterion: str = Field(description="Human-readable criterion, e.g. 'KE < 1e-4 M g d_mean after 0.2 s'.")
    kinetic_energy_ratio_threshold: float = Field(gt=0.0)
    kinetic_energy_ratio: float = Field(ge=0.0, description="KE / (M g d_mean) at release.")
    time_s: float = Field(ge=0.0, description="Settling time, s.")
    steps: int = Field(ge=0)
    converged: bool = Field(description="False when max_time_s was reached first (then a warning).")


class ContactSummary(ResultModel):
    """Timing of the stiffest/lightest contact present (pairs and walls)."""

    collision_time_s: float | None = Field(
        gt=0.0, description="Contact duration t_c, s; null when the contact is over-damped.")
    restitution: float = Field(ge=0.0, le=1.0, description="Normal restitution coefficient.")
    limiting_contact: str | None = Field(None, description='e.g. "particle-wall normal".')
    stable_dt_s: float | None = Field(None, gt=0.0, description="Largest stable dt, s.")
    reference_time_s: float | None = Field(
        None, gt=0.0, description="Time dt fractions refer to: t_c, or pi/omega when over-damped, s.")


class NumericsSummary(ResultModel):
    """Integration. steps = settling_steps + collapse_steps. max_overlap_ratio is the
    largest overlap over the smaller radius of its contact during the whole run."""

    dt_s: float = Field(gt=0.0)
    dt_fraction_of_tc: float | None = Field(None, gt=0.0, description="dt / reference_time_s.")
    steps: int = Field(ge=0)
    settling_steps: int = Field(ge=0)
    collapse_steps: int = Field(ge=0)
    max_overlap_ratio: float = Field(ge=0.0)
    max_energy_error_ratio: float | None = Field(
        None, ge=0.0, description="Largest |energy balance error| / initial energy.")
    integrator: str | None = Field(None, description='e.g. "velocity Verlet".')

    @model_validator(mode="after")
    def _steps_add_up(self) -> NumericsSummary:
        if self.steps != self.settling_steps + self.collapse_steps:
            raise ValueError(f"numerics.steps = {self.steps} must equal settling_steps + "
                             f"collapse_steps = {self.settling_steps + self.collapse_steps}")
        return self


def _same_lengths(named: dict[str, list | None]) -> None:
    lengths = {name: len(values) for name, values in named.items() if values is not None}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"series must have equal lengths, got {lengths}")


class RunoutSummary(ResultModel):
    """Run-out L(t): distance from the back wall within which mass_fraction of the mass
    lies; front: furthest surface of the main connected mass; furthest: max(y + r)."""

    mass_fraction: float = Field(gt=0.0, le=1.0)
    final_m: float = Field(ge=0.0)
    time_s: list[float]
    length_m: list[float]
    front_m: list[float] | None = None
    furthest_m: list[float] | None = None
    final_front_m: float | None = Field(None, ge=0.0)
    final_furthest_m: float | None = Field(None, ge=0.0)

    @model_validator(mode="after")
    def _series(self) -> RunoutSummary:
        _same_lengths({"time_s": self.time_s, "length_m": self.length_m,
                       "front_m": self.front_m, "furthest_m": self.furthest_m})
        return self


class ProfilesSummary(ResultModel):
    """Free-surface profile along the channel (full h(y, t) is in result.h5)."""

    definition: str = Field(description="How the free surface is defined from the particles.")
    bin_width_m: float = Field(gt=0.0)
    y_m: list[float] = Field(description="Bin centres, m.")
    final_height_m: list[float] = Field(description="h(y) at the last output time, m.")
    final_back_wall_height_m: float = Field(ge=0.0)
    final_slope_angle_deg: float | None = Field(None, description="Slope of the final deposit, degrees.")

    @model_validator(mode="after")
    def _series(self) -> ProfilesSummary:
        _same_lengths({"y_m": self.y_m, "final_height_m": self.final_height_m})
        return self


class FieldsSummary(ResultModel):
    """The coarse-graining grid actually used (also when only peaks were asked for)."""

    spacing_m: float = Field(gt=0.0)
    kernel_width_m: float = Field(gt=0.0)
    cutoff_multiple: float = Field(gt=0.0)
    ny: int = Field(ge=1)
    nz: int = Field(ge=1)
    frames: int = Field(ge=0, description="Number of output times.")
    stored: bool = Field(description='True when written to result.h5 ("fields" requested).')


class Peak(ResultModel):
    """Extreme of one coarse-grained velocity component over space and time."""

    value_m_s: float
    time_s: float
    y_m: float
    z_m: float


class PeaksSummary(ResultModel):
    """The seed's Table 2: peak v_y and most negative v_z of the coarse-grained field."""

    vy: Peak
    vz: Peak
    min_density_kg_m3: float | None = Field(
        None, ge=0.0, description="Grid cells below this density were not considered.")


class CostSummary(ResultModel):
    """particle_steps counts settling and collapse; particle_steps_per_s divides it by the
    wall time spent stepping (compilation excluded)."""

    wall_time_s: float = Field(ge=0.0)
    particle_steps: int = Field(ge=0)
    particle_steps_per_s: float = Field(ge=0.0)
    compile_time_s: float = Field(ge=0.0)
    settling_wall_time_s: float | None = Field(None, ge=0.0)
    collapse_wall_time_s: float | None = Field(None, ge=0.0)


class ErrorEstimate(ResultModel):
    """Estimated absolute error of one quantity, in the unit its key names. Never
    invented: without a source, method and absolute_error are null and note says why."""

    method: Literal["study", "seed_ensemble", "companion_run"] | None
    absolute_error: float | None = Field(ge=0.0)
    samples: int | None = Field(None, ge=1, description="Runs the estimate is based on.")
    note: str | None = None

    @model_validator(mode="after")
    def _honest(self) -> ErrorEstimate:
        if (self.method is None) != (self.absolute_error is None):
            raise ValueError("method and absolute_error are null together or given together")
        if self.method is None and not self.note:
            raise ValueError("an estimate that is not available needs a note saying so")
        return self

    @classmethod
    def unavailable(cls, note: str) -> ErrorEstimate:
        return cls(method=None, absolute_error=None, note=note)


class ErrorEstimates(ResultModel):
    runout_m: ErrorEstimate
    peak_vy_m_s: ErrorEstimate
    peak_vz_m_s: ErrorEstimate


class AccuracySummary(ResultModel):
    """The time-step level the run used and what is known about its error (issue 5)."""

    dt_fraction_of_tc: float | None = Field(gt=0.0, description="null when an absolute dt_s was given "
                                            "and t_c is undefined (over-damped).")
    dt_s: float = Field(gt=0.0)
    seeds: list[int] = Field(default_factory=list, description="Seeds run: main seed, then the ensemble.")
    estimates: ErrorEstimates


class RunResult(ResultModel):
    """The whole result.json. Blocks for outputs that were not requested are null."""

    schema_version: Literal[1] = 1
    column: ColumnSummary
    settling: SettlingSummary
    contact: ContactSummary
    numerics: NumericsSummary
    runout: RunoutSummary
    profiles: ProfilesSummary | None = None
    fields: FieldsSummary | None = None
    peaks: PeaksSummary | None = None
    cost: CostSummary
    accuracy: AccuracySummary
    warnings: list[str] = Field(default_factory=list)
