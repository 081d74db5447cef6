"""What every bench-test and equipment scene kind shares with the column collapse: the
grains, their contact law and gravity, and the checks every vessel makes (a size of at
least four grains, a Hertz impact speed at least the scene's highest fall)."""

from __future__ import annotations

from . import limits as L
from .base import RequestModel
from .errors import Problem
from .scene import Contact, Material, Particles, fall_speed_m_s

VESSEL_SIZE_M = L.Range(0.005, 10.0, "m")
#: solid fraction a settled random fill is estimated at, for the fill heights a request implies
PACKING = 0.6


class KindSceneBase(RequestModel):
    """What every bench-test kind shares with the column: the grains and their contacts."""

    material: Material
    particles: Particles
    contact: Contact
    gravity_m_s2: float = L.bounded(L.GRAVITY_M_S2, "Magnitude of gravity, along -z, m/s^2.")

    def solid_volume_m3(self) -> float:
        return self.particles.solid_volume_m3(self.material.density_kg_m3)

    def fall_height_m(self) -> float:  # the most a grain of the scene falls (the Hertz impact speed)
        raise NotImplementedError

    def estimated_column_height_m(self) -> float:  # the settled fill's height (the expected rest time)
        raise NotImplementedError

    def wall_motion(self) -> tuple[float, str] | None:
        """(fastest wall speed, m/s, the field that sets it); None where no wall moves."""
        return None

    def _size_problems(self, where: tuple[str, ...], size_m: float, what: str) -> list[Problem]:
        diameter_m = 2.0 * self.particles.psd.max_radius_m
        if diameter_m * 4.0 <= size_m:
            return []
        return [Problem(where, "geometry", f"scene.{'.'.join(where)} = {size_m:g} m must be at least 4 largest "
                        f"particle diameters ({4 * diameter_m:g} m) {what}", size_m)]

    def _impact_problems(self) -> list[Problem]:
        block = self.contact.hertz_mindlin if self.contact.law_model == "hertz_mindlin" else None
        least = fall_speed_m_s(self.gravity_m_s2, self.fall_height_m())
        if block is None or block.impact_speed_m_s is None or block.impact_speed_m_s >= least:
            return []
        return [Problem(("contact", "hertz_mindlin", "impact_speed_m_s"), "below_fall_speed",
                        f"contact.hertz_mindlin.impact_speed_m_s = {block.impact_speed_m_s:g} m/s is below "
                        f"{least:.4g} m/s, the speed of the scene's highest fall: give at least that, or leave it "
                        "out", {"minimum_m_s": least})]
