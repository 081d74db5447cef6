"""Parameters of the requested observables (the top-level `observables` object).

Each block tunes one entry of the request's `outputs` list; a block for an output that is
not requested is refused (it would be silently ignored). Defaults that depend on the
scene (the largest radius) are null here and resolved by `SimulationRequest`'s
`field_grid()` / `profile_bin_width_m()`, so every consumer resolves them the same way.
"""

from __future__ import annotations

from pydantic import Field

from . import limits as L
from .base import RequestModel


class FieldGrid(RequestModel):
    """Coarse-grained fields (seed eq. 4): a Gaussian kernel of width w on a regular (y, z)
    grid, averaged over the channel width, cut off at `cutoff_multiple` x w."""

    spacing_m: float | None = L.bounded(
        L.GRID_SPACING_M, "Grid spacing in y and z, m; default the largest particle radius.", None)
    kernel_width_m: float | None = L.bounded(
        L.KERNEL_WIDTH_M, "Gaussian kernel width w, m; default the largest particle radius "
        "(the seed's w = max R).", None)
    cutoff_multiple: float = L.bounded(
        L.CUTOFF_MULTIPLE, "Kernel cut-off distance in kernel widths.", L.DEFAULT_CUTOFF_MULTIPLE)


class ProfileBins(RequestModel):
    """Free-surface profiles h(y, t): bins along the channel, averaged over the width."""

    bin_width_m: float | None = L.bounded(
        L.BIN_WIDTH_M, "Bin width along y, m; default the largest particle diameter.", None)


class RunoutOptions(RequestModel):
    """Run-out L(t): the distance from the back wall holding `mass_fraction` of the mass."""

    mass_fraction: float = L.bounded(
        L.MASS_FRACTION, "Mass fraction defining the run-out (the seed uses 0.95).",
        L.DEFAULT_MASS_FRACTION)


class Observables(RequestModel):
    """Tuning of the observables. `fields` applies when "fields" or "peaks" is requested
    (peaks are found on the coarse-grained fields), `profiles` when "profiles" is."""

    runout: RunoutOptions = Field(default_factory=RunoutOptions)
    fields: FieldGrid | None = Field(None, description='Field grid; with "fields" or "peaks" only.')
    profiles: ProfileBins | None = Field(None, description='Profile bins; with "profiles" only.')
