"""`scene.kind`: the scene as a seam (issue 27). The column collapse (api_schemas.scene.Scene,
`kind` absent or "column_collapse") and the bench tests of bulk-solids handling, each a
geometry block beside the material, particles and contact law that every kind shares:

- `cylinder_lift`: grains settled in a vertical tube on a floor; the tube is lifted (or
  removed at once); the heap's angle of repose, run-out radius and final height.
- `hopper_discharge`: a flat-bottomed or conical silo, filled and settled, its outlet
  opened; the discharged mass over time, the steady mass flow rate, bulk density.
- `rotating_drum`: a horizontal drum part filled, turning at a speed (rpm or Froude
  number); the dynamic angle of repose, the regime and the drive torque.
- `equipment` (api_schemas.equipment): the designer's own, named mesh walls (stored STL,
  shipped, inline or primitives) that move or go at a time, a fill, measuring planes,
  regions and a deposit grid.

The union's discriminator reads `kind` and takes a body without one for the column collapse,
so every earlier request means what it meant.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import Discriminator, Field, Tag, model_validator

from . import limits as L
from .base import RequestModel
from .errors import Problem, json_paths_of, raise_problems
from .equipment import EquipmentScene
from .kind_scene import PACKING, VESSEL_SIZE_M
from .kind_scene import KindSceneBase as _KindScene
from .scene import Scene

SceneKindName = Literal["column_collapse", "cylinder_lift", "hopper_discharge", "rotating_drum", "equipment"]
SCENE_KINDS: tuple[str, ...] = ("column_collapse", "cylinder_lift", "hopper_discharge", "rotating_drum", "equipment")
LIFT_SPEED_M_S = L.Range(0.0, 100.0, "m/s", low_exclusive=True)
CONE_HALF_ANGLE_DEG = L.Range(5.0, 85.0, "deg")
FILL_FRACTION = L.Range(0.05, 0.7)
DRUM_RPM = L.Range(0.0, 1000.0, "rpm", low_exclusive=True)
FROUDE = L.Range(0.0, 1.0, low_exclusive=True, high_exclusive=True)


class LiftCylinder(RequestModel):
    """The tube the grains settle in, and how it is taken away."""

    radius_m: float = L.bounded(VESSEL_SIZE_M, "Inner radius R0 of the tube, m.")
    lift_speed_m_s: float | None = L.bounded(
        LIFT_SPEED_M_S, "Speed the tube is lifted at, m/s; null: removed at once (the fast lift of Lube et al. "
        "2004).", None)
    floor_radius_m: float | None = L.bounded(
        VESSEL_SIZE_M, "Radius of the floor the heap spreads on, m; a grain beyond it is lost. Default: R0 (1 + "
        "3 a) + 10 largest diameters, beyond Lube et al.'s run-out.", None)


class CylinderLiftScene(_KindScene):
    """The lifting-cylinder heap (static angle of repose; axisymmetric collapse)."""

    cross_field_rules = ("cylinder.radius_m is at least 4 largest particle diameters",
                         "the floor reaches beyond the tube")
    kind: Literal["cylinder_lift"]
    cylinder: LiftCylinder

    def estimated_column_height_m(self) -> float:
        return self.solid_volume_m3() / (PACKING * math.pi * self.cylinder.radius_m**2)

    def aspect_ratio_estimate(self) -> float:
        return self.estimated_column_height_m() / self.cylinder.radius_m

    def floor_radius(self) -> float:
        if self.cylinder.floor_radius_m is not None:
            return self.cylinder.floor_radius_m
        r0 = self.cylinder.radius_m
        return r0 * (1.0 + 3.0 * self.aspect_ratio_estimate()) + 20.0 * self.particles.psd.max_radius_m

    def fall_height_m(self) -> float:
        return self.estimated_column_height_m()

    def wall_motion(self) -> tuple[float, str] | None:
        speed = self.cylinder.lift_speed_m_s
        return None if speed is None else (speed, "scene.cylinder.lift_speed_m_s")

    @model_validator(mode="after")
    def _fits(self) -> CylinderLiftScene:
        problems = self._size_problems(("cylinder", "radius_m"), self.cylinder.radius_m, "across the tube")
        if self.cylinder.floor_radius_m is not None and self.cylinder.floor_radius_m <= self.cylinder.radius_m:
            problems.append(Problem(("cylinder", "floor_radius_m"), "geometry",
                                    f"scene.cylinder.floor_radius_m = {self.cylinder.floor_radius_m:g} m must be "
                                    f"above the tube's radius {self.cylinder.radius_m:g} m", self.cylinder.floor_radius_m))
        raise_problems("CylinderLiftScene", problems + self._impact_problems())
        return self


class Hopper(RequestModel):
    """A cylindrical silo with a flat or conical bottom and a central circular outlet."""

    shape: Literal["flat", "conical"] = Field("flat", description='"flat": a flat bottom; "conical": a cone '
                                              "down to the outlet.")
    diameter_m: float = L.bounded(VESSEL_SIZE_M, "Inner diameter of the silo's cylinder, m.")
    height_m: float = L.bounded(VESSEL_SIZE_M, "Height of the cylinder above the bottom (or the cone's top), m.")
    outlet_diameter_m: float = L.bounded(VESSEL_SIZE_M, "Diameter D of the circular outlet, m.")
    cone_half_angle_deg: float | None = L.bounded(
        CONE_HALF_ANGLE_DEG, 'Half angle of the cone from the vertical, degrees (shape "conical" only).', None)


class HopperDischargeScene(_KindScene):
    """Hopper or silo discharge (mass flow rate; Beverloo)."""

    cross_field_rules = ("hopper.outlet_diameter_m is at least 4 largest particle diameters and below "
                         "hopper.diameter_m", 'hopper.cone_half_angle_deg with shape "conical" only (and '
                         "required there)", "the settled fill fits in the silo")
    kind: Literal["hopper_discharge"]
    hopper: Hopper

    def cone_height_m(self) -> float:
        h = self.hopper
        if h.shape != "conical":
            return 0.0
        return 0.5 * (h.diameter_m - h.outlet_diameter_m) / math.tan(math.radians(h.cone_half_angle_deg))

    def estimated_column_height_m(self) -> float:
        """Fill height above the outlet, m: the cone's volume first, then the cylinder's."""
        h = self.hopper
        volume = self.solid_volume_m3() / PACKING
        cone = self.cone_height_m()
        r0, r1 = 0.5 * h.outlet_diameter_m, 0.5 * h.diameter_m
        cone_volume = math.pi * cone * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0
        if volume <= cone_volume and cone > 0.0:
            return cone * (volume / cone_volume) ** (1.0 / 3.0)
        return cone + (volume - cone_volume) / (math.pi * r1 * r1)

    def fall_height_m(self) -> float:
        """From the silo's top to the sink, 3 outlet diameters below the outlet
        (engine.scenes.hopper_discharge.SINK_DIAMETERS), where a discharged grain leaves the run."""
        return self.cone_height_m() + self.hopper.height_m + 3.0 * self.hopper.outlet_diameter_m

    @model_validator(mode="after")
    def _fits(self) -> HopperDischargeScene:
        h = self.hopper
        problems = self._size_problems(("hopper", "outlet_diameter_m"), h.outlet_diameter_m, "to let grains out")
        if h.outlet_diameter_m >= h.diameter_m:
            problems.append(Problem(("hopper", "outlet_diameter_m"), "geometry",
                                    f"scene.hopper.outlet_diameter_m = {h.outlet_diameter_m:g} m must be below "
                                    f"scene.hopper.diameter_m = {h.diameter_m:g} m", h.outlet_diameter_m))
        if (h.shape == "conical") != (h.cone_half_angle_deg is not None):
            problems.append(Problem(("hopper", "cone_half_angle_deg"), "cone",
                                    'scene.hopper.cone_half_angle_deg is required with shape "conical" and '
                                    "applies to it only", h.cone_half_angle_deg))
        if not problems:
            fill = self.estimated_column_height_m()
            top = self.cone_height_m() + h.height_m
            if fill > top:
                problems.append(Problem(("particles", "count" if self.particles.count is not None else "total_mass_kg"),
                                        "column_fit", f"the settled fill would be about {fill:.3g} m high above the "
                                        f"outlet, above the silo's top at {top:.3g} m: fewer grains, or a taller silo",
                                        self.particles.count or self.particles.total_mass_kg,
                                        {"estimated_height_m": fill}))
            else:
                problems += self._impact_problems()
        raise_problems("HopperDischargeScene", problems)
        return self


class Drum(RequestModel):
    """A horizontal drum turning about its axis (along y), end walls at y = 0 and depth."""

    diameter_m: float = L.bounded(VESSEL_SIZE_M, "Inner diameter of the drum, m.")
    depth_m: float = L.bounded(VESSEL_SIZE_M, "Axial depth between the end walls, m.")
    speed_rpm: float | None = L.bounded(DRUM_RPM, "Rotation speed, rpm (or froude_number).", None)
    froude_number: float | None = L.bounded(FROUDE, "Froude number w^2 R / g (or speed_rpm).", None)


class RotatingDrumScene(_KindScene):
    """The rotating drum (dynamic angle of repose; Mellmann's regimes)."""

    cross_field_rules = ("exactly one of drum.speed_rpm and drum.froude_number",
                         "drum.depth_m and drum.diameter_m are at least 4 largest particle diameters",
                         "the settled bed fills at most 70% of the drum")
    kind: Literal["rotating_drum"]
    drum: Drum

    def angular_speed_rad_s(self) -> float:
        d = self.drum
        if d.speed_rpm is not None:
            return d.speed_rpm * 2.0 * math.pi / 60.0
        return math.sqrt(d.froude_number * self.gravity_m_s2 / (0.5 * d.diameter_m))

    def froude(self) -> float:
        return self.angular_speed_rad_s() ** 2 * 0.5 * self.drum.diameter_m / self.gravity_m_s2

    def bed_fraction(self) -> float:
        d = self.drum
        return self.solid_volume_m3() / PACKING / (math.pi * 0.25 * d.diameter_m**2 * d.depth_m)

    def estimated_column_height_m(self) -> float:
        return self.drum.diameter_m * min(1.0, self.bed_fraction())

    def fall_height_m(self) -> float:
        return self.drum.diameter_m

    def wall_motion(self) -> tuple[float, str] | None:
        field = "scene.drum.speed_rpm" if self.drum.speed_rpm is not None else "scene.drum.froude_number"
        return self.angular_speed_rad_s() * 0.5 * self.drum.diameter_m, field

    @model_validator(mode="after")
    def _fits(self) -> RotatingDrumScene:
        d = self.drum
        problems = self._size_problems(("drum", "depth_m"), d.depth_m, "between the end walls")
        problems += self._size_problems(("drum", "diameter_m"), d.diameter_m, "across the drum")
        if (d.speed_rpm is None) == (d.froude_number is None):
            problems.append(Problem(("drum", "speed_rpm"), "one_of", "give exactly one of scene.drum.speed_rpm "
                                    "and scene.drum.froude_number", d.speed_rpm))
        if not problems and self.bed_fraction() > FILL_FRACTION.high:
            problems.append(Problem(("particles", "count" if self.particles.count is not None else "total_mass_kg"),
                                    "column_fit", f"the settled bed would fill about {self.bed_fraction():.2f} of the "
                                    f"drum, above {FILL_FRACTION.high:g}: fewer grains or a larger drum",
                                    self.particles.count or self.particles.total_mass_kg))
        if not problems:
            problems += self._impact_problems()
        raise_problems("RotatingDrumScene", problems)
        return self


def scene_kind_of(value: Any) -> str:
    """The union's tag: `kind`, or the column collapse when a body has none."""
    kind = value.get("kind") if isinstance(value, dict) else getattr(value, "kind", None)
    return kind or "column_collapse"


AnyScene = Annotated[
    Union[Annotated[Scene, Tag("column_collapse")], Annotated[CylinderLiftScene, Tag("cylinder_lift")],
          Annotated[HopperDischargeScene, Tag("hopper_discharge")], Annotated[RotatingDrumScene, Tag("rotating_drum")],
          Annotated[EquipmentScene, Tag("equipment")]],
    Discriminator(scene_kind_of, custom_error_type="scene_kind",
                  custom_error_message=f"scene.kind must be one of {', '.join(SCENE_KINDS)}")]


#: A scene's errors at the request's own paths (the kind's tag left out of `loc`:
#: `scene.hopper.outlet_diameter_m`, as the JSON reads).
scene_json_paths = json_paths_of(SCENE_KINDS)
