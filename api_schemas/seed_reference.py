"""The seed paper's reported values for its four cases: the one copy.

Torres-Serra et al., "Discrete element modelling of granular column collapse tests with
industrial applications" (shared/seed/000_b45b5ae25929ff16.txt), Section 3: column height
H, final run-out L (95 % of the mass, read at t = 1 s), total mass, and the contact time and
restitution it reports. Used by the presets' descriptions (api_schemas.presets), the plots
(runout.writers.plots), the CLI summary (`runout run`) and benchmarks/validation.py.

Table 2 (peak v_y and v_z with their times) is an image in the copy of the paper this
project holds; its numbers were not transcribed, so the peak fields are None ("not in our
copy") rather than guessed. Fill them in here, once, when a readable copy is at hand.

Why our values differ from these is explained in docs/validation.md (section
`WHY_SECTION`); `SeedCase.pointer` is the one-line reference the plots and the CLI print.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Where the differences are explained (path from the repository root, with its anchor).
WHY_DOC = "docs/validation.md"
WHY_SECTION = "#what-agrees-what-does-not-and-why"
#: The short reason, the same for the four cases: the column's packing (H) differs.
WHY = "packing differs"
#: What stands in for a value the paper reports only in an image (Table 2).
NOT_IN_OUR_COPY = "not in our copy of the paper"


@dataclass(frozen=True)
class SeedCase:
    """One of the seed's cases as the paper reports it (SI units; None: not available)."""

    preset: str
    particle_count: int
    psd: str
    """"monodisperse" or "polydisperse"."""
    aspect_ratio: float
    """The nominal a = H / 0.150 m by which the paper names the case (1.1 or 2.2)."""
    height_m: float
    """Column height H at release."""
    runout_m: float
    """Final run-out L, 95 % of the mass, read "after run-out, at t = 1 s"."""
    total_mass_kg: float
    collision_time_s: float
    """Contact time t_c the paper reports (ours differs for the polydisperse cases)."""
    restitution: float
    runout_at_s: float = 1.0
    peaks: dict[str, tuple[float, float]] | None = None
    """Table 2: {"vy": (value m/s, time s), "vz": (...)}; None: not in our copy."""

    @property
    def has_peaks(self) -> bool:
        return self.peaks is not None

    def pointer(self) -> str:
        """Where the reason for the difference is: "(see docs/validation.md: packing differs)"."""
        return f"(see {WHY_DOC}: {WHY})"

    def values_line(self) -> str:
        """H and L as the paper reports them, e.g. "H = 0.165 m, L = 0.387 m"."""
        return f"H = {self.height_m:.3f} m, L = {self.runout_m:.3f} m"

    def peaks_line(self) -> str:
        """Table 2's peaks, or that they are not in our copy of the paper."""
        if not self.has_peaks:
            return f"Table 2 peaks {NOT_IN_OUR_COPY}"
        (vy, t_vy), (vz, t_vz) = self.peaks["vy"], self.peaks["vz"]
        return f"peak v_y = {vy:.3f} m/s at t = {t_vy:.2f} s, peak v_z = {vz:.3f} m/s at t = {t_vz:.2f} s"

    def peak_line(self, component: str) -> str:
        """One component of Table 2 ("vy" or "vz") for a velocity map."""
        symbol = "v_y" if component == "vy" else "v_z"
        if not self.has_peaks:
            return f"seed paper: peak {symbol} (Table 2) {NOT_IN_OUR_COPY}"
        value, when = self.peaks[component]
        return f"seed paper: peak {symbol} = {value:.3f} m/s at t = {when:.2f} s {self.pointer()}"

    def summary_line(self) -> str:
        """The line the CLI and the plots show: "seed paper: H = ..., L = ... (see ...)"."""
        return f"seed paper: {self.values_line()} {self.pointer()}"


SEED_CASES: dict[str, SeedCase] = {
    case.preset: case for case in (
        SeedCase("paper-mono-a1.1", 500, "monodisperse", 1.1, 0.165, 0.387, 4.189,
                 1.438e-3, 0.918),
        SeedCase("paper-poly-a1.1", 405, "polydisperse", 1.1, 0.167, 0.418, 4.245,
                 3.325e-4, 0.686),
        SeedCase("paper-mono-a2.2", 1000, "monodisperse", 2.2, 0.336, 0.572, 8.378,
                 1.438e-3, 0.918),
        SeedCase("paper-poly-a2.2", 809, "polydisperse", 2.2, 0.326, 0.603, 8.4806,
                 3.325e-4, 0.686),
    )
}
"""Preset name -> the seed paper's values for that case (the seed's order)."""
