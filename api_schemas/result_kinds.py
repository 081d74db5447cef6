"""result.json of a bench-test scene kind (issue 27): the common core every kind shares
(the fill, the contact law as used, the numerics, cost, accuracy, warnings, lost grains) and
one block per kind: `heap` (cylinder_lift), `discharge` (hopper_discharge), `drum`
(rotating_drum), `equipment`. The column collapse keeps its own layout (api_schemas.result.RunResult).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from .result import (ContactSummary, CostSummary, CrossCheckSummary, EngineInfo, PsdSummary, ResultModel,
                     SettlingSummary, SoftwareInfo)


class FillSummary(ResultModel):
    """The grains as they stood, settled, at the trigger (t = 0)."""

    particle_count: int = Field(ge=1)
    total_mass_kg: float = Field(gt=0.0)
    height_m: float | None = Field(gt=0.0, description="Top of the highest grain at the trigger, m; for equipment "
                                   "the settled bed's height (that top less the bottom of the lowest grain); null "
                                   "for a pour (nothing stands in the equipment then).")
    bulk_density_kg_m3: float | None = Field(
        None, gt=0.0, description="Mass of the grains in the fill's core (away from the walls) over its volume, "
        "kg/m^3; null when the fill is too small for the margins.")
    psd: PsdSummary
    settling: SettlingSummary
    settled_max_overlap_ratio: float | None = None


class KindNumerics(ResultModel):
    """How the scene was stepped."""

    dt_s: float = Field(gt=0.0)
    dt_fraction_of_tc: float | None = None
    steps: int = Field(ge=0, description="Time steps in all: settling + after the trigger.")
    settling_steps: int = Field(ge=0)
    steps_after_trigger: int = Field(ge=0)
    max_overlap_ratio: float = Field(ge=0.0)
    neighbour_rebuilds: int | None = Field(None, ge=0)
    kernel_variant: str | None = None
    energy_check: bool = Field(description="Whether the energy-rise guard ran after the trigger (off where a "
                               "wall moves: it does work on the grains).")
    stop_reason: Literal["at_rest", "done", "end_time"] = Field(
        description='"at_rest": the kinetic-energy criterion held over its window; "done": the kind\'s own '
        'end (a silo emptied); "end_time": run.end_time_s came first.')
    stopped_at_s: float = Field(ge=0.0, description="Time of the last step after the trigger, s.")
    walls: list[str] = Field(description="The walls the scene was built with, by name (planes and meshes).")
    integrator: str | None = None


class HeapBlock(ResultModel):
    """cylinder_lift: the heap at rest."""

    angle_of_repose_deg: float | None = Field(description="Angle of the flank, mean over azimuthal sectors, "
                                              "degrees; null when too few sectors had a flank to fit.")
    angle_of_repose_sigma_deg: float | None = Field(description="Its standard error over the sectors, degrees.")
    angle_method: str
    runout_radius_m: float = Field(ge=0.0, description="Radius holding mass_fraction of the mass, m.")
    edge_radius_m: float | None = Field(None, ge=0.0, description=(
        "The deposit's edge, m: the outermost reach of the grains linked to the heap's core by gaps under one "
        "grain diameter; grains that rolled further away do not count. The extent Lube et al. "
        "2004 measure (engine.observables.heap.edge_radius_m); null in results made before it."))
    final_height_m: float = Field(ge=0.0, description="Top of the highest grain at the end, m.")
    aspect_ratio: float = Field(gt=0.0, description="a = H0 / R0 of the settled column.")
    initial_height_m: float = Field(gt=0.0)
    cylinder_radius_m: float = Field(gt=0.0)
    lift_speed_m_s: float | None = None
    mass_fraction: float = Field(gt=0.0, le=1.0)
    profile: dict[str, Any] = Field(description="h(r): r_m, h_m, bin_width_m (the top of the highest grain per annulus).")
    lube_2004: dict[str, Any] = Field(description="Lube et al. 2004's axisymmetric laws at this a, beside the measured ratios.")
    angle_window_m: list[float] | None = None
    sector_angles_deg: list[float | None] | None = None
    time_s: list[float] = Field(default_factory=list)
    runout_radius_series_m: list[float] = Field(default_factory=list)
    height_series_m: list[float] = Field(default_factory=list)


class DischargeBlock(ResultModel):
    """hopper_discharge: the discharge."""

    mass_flow_kg_s: float | None = Field(description="Steady mass flow rate, kg/s; null when it could not be fitted.")
    mass_flow_sigma_kg_s: float | None = Field(description="Its standard error, kg/s.")
    mass_flow_method: str
    steady_window_s: list[float] | None = Field(description="[t0, t1] of the fit, s after opening.")
    bulk_density_kg_m3: float | None = None
    time_to_empty_s: float | None = Field(description="When 99% of what left had left, s; null if still leaving.")
    residual_mass_kg: float | None = Field(description="Mass left above the outlet at the end, kg.")
    flow_pattern: Literal["mass", "funnel", "none"] | None = Field(
        description="Mass or funnel flow (a heuristic: wall vs axis speeds at 30% discharged); null when unseen.")
    shape: Literal["flat", "conical"]
    outlet_diameter_m: float = Field(gt=0.0)
    diameter_m: float = Field(gt=0.0)
    fill_height_m: float | None = None
    fill_mass_kg: float | None = None
    beverloo: dict[str, Any] | None = Field(None, description="Beverloo's correlation at mid-range constants: a reference.")
    time_s: list[float] = Field(default_factory=list)
    discharged_kg: list[float] = Field(default_factory=list)


class DrumBlock(ResultModel):
    """rotating_drum: the steady state."""

    dynamic_angle_deg: float | None = Field(description="Angle of the free surface, mean over the steady window, "
                                            "degrees; null with too few samples.")
    dynamic_angle_sigma_deg: float | None = Field(description="Its block-averaged standard error, degrees.")
    angle_method: str
    froude_number: float = Field(gt=0.0, description="w^2 R / g.")
    speed_rpm: float = Field(gt=0.0)
    regime: Literal["slipping", "slumping", "rolling", "cascading", "cataracting", "centrifuging"] | None = Field(
        description="Mellmann's form of motion read from the grains' motion over the steady window "
                    "(engine.observables.drum.regime_from_flow).")
    regime_method: str | None = None
    regime_evidence: dict[str, Any] | None = Field(
        None, description="The measurements behind `regime`: quiet_fraction (samples with almost no grain off "
                          "the solid-body rotation), avalanches, the medians of the flowing, airborne and "
                          "near-wall shares and of the surface's bend, and shell_speed_ratio_median (how fast the "
                          "grains at the shell go with it: 1 carried, near 0 slipping).")
    flowing_layer_thickness_m: float | None = Field(
        None, description="Depth of the flowing layer on the centre line (where the downslope velocity changes "
                          "sign), mean over the steady window, m.")
    flowing_layer_thickness_sigma_m: float | None = Field(None, description="Its block-averaged standard error, m.")
    mellmann_regimes: list[str] = Field(description="The regimes Mellmann 2001 gives for this Froude number.")
    torque_n_m: float | None = Field(description="Mean drive torque over the steady window, N m (what turns "
                                     "the drum at its speed).")
    diameter_m: float = Field(gt=0.0)
    depth_m: float = Field(gt=0.0)
    fill_fraction: float | None = Field(None, description="Solid volume of the grains over the drum's volume.")
    steady_window_s: list[float] | None = None
    time_s: list[float] = Field(default_factory=list)
    angle_series_deg: list[float | None] = Field(default_factory=list)


class PlaneFlow(ResultModel):
    """equipment: the mass through one measuring plane (+ along its normal)."""

    name: str
    mass_flow_kg_s: float | None = Field(description="Steady net mass flow, kg/s: the slope over 20%-80% of the net "
                                         "mass through the plane; null when it could not be fitted.")
    mass_flow_sigma_kg_s: float | None = Field(description="Its standard error, kg/s.")
    mass_flow_method: str
    steady_window_s: list[float] | None = None
    net_mass_kg: float = Field(description="Net mass through the plane over the run, kg (forward - back).")
    forward_mass_kg: float = Field(ge=0.0)
    back_mass_kg: float = Field(ge=0.0)
    mean_mass_flow_kg_s: float | None = Field(description="net_mass_kg over the run's time after the release, kg/s.")
    net_mass_series_kg: list[float] = Field(default_factory=list, description="The net mass at each sample (time_s).")


class WallLoad(ResultModel):
    """equipment: what the grains did to one wall after the release."""

    name: str
    mean_force_n: float = Field(ge=0.0, description="Magnitude of the time-mean force of the grains on the wall, N "
                                "(its impulse over the time from the release to the end, or to its removal).")
    mean_force_vector_n: list[float] = Field(min_length=3, max_length=3)
    mean_torque_n_m: list[float] = Field(min_length=3, max_length=3, description="Time-mean torque about "
                                         "torque_about_m (the motion's centre, as it moves; the origin for a wall "
                                         "that stands), N m.")
    torque_about_m: list[float] = Field(min_length=3, max_length=3)
    peak_force_n: float = Field(ge=0.0, description="The largest mean force over one sample interval, N.")
    removed_at_s: float | None = None
    moves: bool
    own_law: bool = Field(False, description="The wall's own material (scene.walls[i].contact or .hertz_mindlin), not the scene's "
                          "wall law.")
    triangles: int = Field(ge=1)


class RegionAverages(ResultModel):
    """equipment: one region's cell averages over its window (the fields are in result.h5)."""

    name: str
    cells: list[int]
    window_s: list[float] | None
    samples: int = Field(ge=0)
    mean_solid_fraction: float | None
    max_solid_fraction: float | None
    mean_velocity_m_s: list[float] | None
    max_cell_speed_m_s: float | None


class EquipmentBlock(ResultModel):
    """equipment: planes, walls, regions, the deposit."""

    planes: list[PlaneFlow]
    walls: list[WallLoad]
    regions: list[RegionAverages] = Field(default_factory=list)
    deposit: dict[str, Any] | None = Field(None, description="The deposit's height over the grid at the end: "
                                           "max_height_m, mean_height_m (over the cells a grain covers), "
                                           "covered_fraction; the grid itself in result.h5.")
    pour: dict[str, Any] | None = Field(None, description="With scene.pour: the rate asked, the mass and count "
                                        "poured, those still waiting at the end, the batches, when the pour "
                                        "started and ended, the rate achieved, the grains a batch had no room for.")
    runout: dict[str, Any] | None = Field(None, description="The spread along scene.runout's axis: final_m (the "
                                          "distance holding mass_fraction of the mass at the end), series_m.")
    fill_height_m: float | None = None
    fill_mass_kg: float | None = None
    discharged_mass_kg: float = Field(ge=0.0, description="Mass that went below sink_z_m, kg.")
    residual_mass_kg: float = Field(ge=0.0, description="Mass still in the run at the end, kg.")
    domain_m: dict[str, list[float]]
    sink_z_m: float | None = None
    time_s: list[float] = Field(default_factory=list)
    in_equipment_series_kg: list[float] = Field(default_factory=list)


class KindEstimate(ResultModel):
    """One source's error estimate of every numeric observable of the kind's block, by its
    flat name (flat_block: `angle_of_repose_deg`, `planes.outlet.mass_flow_kg_s`), in the
    observable's own unit."""

    method: str
    seeds: int | None = Field(None, ge=2, description="Runs behind a seed spread.")
    observables: dict[str, float] = Field(description="The estimated error of each observable.")
    means: dict[str, float] | None = Field(None, description="The mean over the seeds (the answer is the main "
                                           "run's).")


class KindEstimates(ResultModel):
    """Error estimates by source, as the column's (AccuracySummary): only those that ran."""

    seed_spread: KindEstimate | None = Field(None, description="Sample standard deviation over the main run and "
                                             "run.seeds' runs (other random packings).")
    time_step: KindEstimate | None = Field(None, description="|main run - a companion run at twice the time "
                                           "step| (run.companion_run).")


class KindAccuracy(ResultModel):
    """How far a kind's answers can be trusted: never invented; without a source, a note."""

    dt_s: float = Field(gt=0.0)
    dt_fraction_of_tc: float | None = None
    estimates: KindEstimates | None
    note: str | None = None

    @model_validator(mode="after")
    def _honest(self) -> "KindAccuracy":
        if self.estimates is None and not self.note:
            raise ValueError("accuracy without estimates needs a note saying that none is available")
        return self


class KindResult(ResultModel):
    """result.json of a bench-test scene."""

    schema_version: Literal[1] = 1
    software: SoftwareInfo | None = None
    engine: EngineInfo | None = Field(None, description='The code that stepped the scene after its trigger when '
                                      'run.engine is not "runout" (null: runout\'s own engine).')
    request: dict[str, Any] | None = None
    scene_kind: Literal["cylinder_lift", "hopper_discharge", "rotating_drum", "equipment"]
    fill: FillSummary
    contact: ContactSummary
    numerics: KindNumerics
    heap: HeapBlock | None = None
    discharge: DischargeBlock | None = None
    drum: DrumBlock | None = None
    equipment: EquipmentBlock | None = None
    particles_lost: int = Field(ge=0, description="Grains that escaped the equipment (counted, parked; the run "
                                "fails above 1% of the fill, 5% off a heap's floor).")
    particles_discharged: int | None = Field(None, ge=0, description="Grains that left through the outlet (below "
                                             "the sink, for equipment) and were taken out of the run.")
    cost: CostSummary
    accuracy: KindAccuracy
    cross_check: CrossCheckSummary | None = Field(
        None, description="run.cross_check: each numeric observable of the kind's block on the other engine from the "
        "same settled packing; null without it.")
    warnings: list[str] = Field(default_factory=list)


def flat_block(block: dict | None) -> dict:
    """A block's scalars by dotted name: nested blocks by their key (`runout.final_m`), and
    the named entries of a list by their name (equipment's `planes.outlet.mass_flow_kg_s`,
    `walls.silo.mean_force_n`); other lists (series) left out."""
    flat: dict = {}
    for key, value in (block or {}).items():
        if isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in flat_block(value).items()})
        elif isinstance(value, list) and value and all(isinstance(v, dict) and "name" in v for v in value):
            for entry in value:
                flat.update({f"{key}.{entry['name']}.{k}": v for k, v in flat_block(entry).items() if k != "name"})
        elif not isinstance(value, list):
            flat[key] = value
    return flat


#: The observable a kind's charts and studies lead with (sweeps, studies), by its block's flat name.
KIND_HEADLINES = {"cylinder_lift": "angle_of_repose_deg", "hopper_discharge": "mass_flow_kg_s",
                  "rotating_drum": "dynamic_angle_deg", "equipment": None}
#: The result block of each scene kind.
KIND_BLOCKS = {"cylinder_lift": "heap", "hopper_discharge": "discharge", "rotating_drum": "drum",
               "equipment": "equipment"}


def kind_numbers(block: dict | None) -> dict[str, float]:
    """The finite numeric scalars of a block by flat name (flat_block), booleans left out."""
    import math

    return {k: float(v) for k, v in flat_block(block).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}
