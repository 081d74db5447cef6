"""The run record: everything the writers need from one run, computed once.

The pipeline fills a `RunRecord` from the engine's snapshots and the observables; the
writers (result.json, result.h5, VTK, plots) only read it. Optional parts are None when
the request did not ask for them, so a writer never has to guess whether an empty array
means "not requested" or "nothing there".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Energy keys of `RunRecord.energies` and the H5MD observable each one is stored as.
ENERGY_OBSERVABLES: dict[str, str] = {
    "kinetic_j": "kinetic_energy_j",
    "potential_j": "potential_energy_j",
    "elastic_j": "elastic_energy_j",
}


def _check_shape(name: str, array: np.ndarray, expected: tuple[int, ...]) -> None:
    """Raise ValueError naming the array when its shape is not `expected`."""
    shape = np.shape(array)
    if shape != expected:
        raise ValueError(f"{name} has shape {shape}, expected {expected}")


def _check_1d(name: str, array: np.ndarray) -> int:
    """Return the length of a 1-D array, raising ValueError if it is not 1-D."""
    if np.ndim(array) != 1:
        raise ValueError(f"{name} must be 1-D, got shape {np.shape(array)}")
    return len(array)


@dataclass
class ProfileSeries:
    """Width-averaged free-surface height h(y, t) at the record's output times."""

    y_m: np.ndarray  # (B,) bin centres along the channel
    height_m: np.ndarray  # (T, B)

    def validate(self, n_times: int) -> None:
        """Check that the heights match the bins and the record's T output times."""
        n_bins = _check_1d("profiles.y_m", self.y_m)
        _check_shape("profiles.height_m", self.height_m, (n_times, n_bins))


@dataclass
class FieldSeries:
    """Coarse-grained, width-averaged fields on a (z, y) grid, at their own times.

    The grids may be arrays or h5py datasets of a streamed file (indexed a frame at a time)."""

    y_m: np.ndarray  # (Ny,)
    z_m: np.ndarray  # (Nz,)
    times_s: np.ndarray  # (T,)
    density_kg_m3: np.ndarray  # (T, Nz, Ny)
    vy_m_s: np.ndarray  # (T, Nz, Ny)
    vz_m_s: np.ndarray  # (T, Nz, Ny)

    def validate(self) -> None:
        """Check that every field grid is (T, Nz, Ny) for the stored axes."""
        expected = (
            _check_1d("fields.times_s", self.times_s),
            _check_1d("fields.z_m", self.z_m),
            _check_1d("fields.y_m", self.y_m),
        )
        for name in ("density_kg_m3", "vy_m_s", "vz_m_s"):
            _check_shape(f"fields.{name}", getattr(self, name), expected)


@dataclass
class TrajectorySeries:
    """Particle states sampled at the trajectory interval (S frames of N particles)."""

    step: np.ndarray  # (S,) integer step counter
    time_s: np.ndarray  # (S,)
    position_m: np.ndarray  # (S, N, 3)
    velocity_m_s: np.ndarray  # (S, N, 3)
    angular_velocity_rad_s: np.ndarray  # (S, N, 3)
    radius_m: np.ndarray  # (N,)
    mass_kg: np.ndarray  # (N,)

    def validate(self) -> None:
        """Check frame counts, particle counts and vector shapes agree."""
        n_frames = _check_1d("trajectories.step", self.step)
        _check_shape("trajectories.time_s", self.time_s, (n_frames,))
        n_particles = _check_1d("trajectories.radius_m", self.radius_m)
        _check_shape("trajectories.mass_kg", self.mass_kg, (n_particles,))
        for name in ("position_m", "velocity_m_s", "angular_velocity_rad_s"):
            _check_shape(f"trajectories.{name}", getattr(self, name), (n_frames, n_particles, 3))


@dataclass
class RunRecord:
    """One run's results: the request, the summary tree and the requested series."""

    request: dict
    summary: dict
    times_s: np.ndarray  # (T,) output times since release
    runout_m: np.ndarray  # (T,) mass-quantile run-out
    front_m: np.ndarray  # (T,) front of the connected mass
    furthest_m: np.ndarray  # (T,) furthest particle surface
    energies: dict[str, np.ndarray]  # subset of ENERGY_OBSERVABLES keys, each (T,)
    profiles: ProfileSeries | None = None
    fields: FieldSeries | None = None
    trajectories: TrajectorySeries | None = None
    steps: np.ndarray | None = None  # (T,) step counter at the output times (H5MD `step`)
    # peak table of the stored fields, for the velocity maps, even when "peaks" was not
    # asked for (then it is not in the summary)
    peaks: dict | None = None
    # the FrameStream (runout.writers.h5frames) whose file already holds `fields` and
    # `trajectories` (then these are views of its datasets, read a frame at a time)
    frames: object | None = None
    # velocity maps drawn ahead while the run went on (runout.plot_drafts.PlotDrafts)
    drafts: object | None = None
    # ParaView frames written while the run went on (runout.writers.vtk_ahead.ParaViewAhead)
    paraview_ahead: object | None = None

    @property
    def channel(self) -> dict | None:
        """The request's `scene.channel` (length_m, width_m, height_m, reservoir_length_m)."""
        scene = self.request.get("scene") if isinstance(self.request, dict) else None
        channel = scene.get("channel") if isinstance(scene, dict) else None
        return channel if isinstance(channel, dict) else None

    def validate(self) -> RunRecord:
        """Raise ValueError if any array disagrees with the others; return self."""
        n_times = _check_1d("times_s", self.times_s)
        for name in ("runout_m", "front_m", "furthest_m"):
            _check_shape(name, getattr(self, name), (n_times,))
        for key, values in self.energies.items():
            if key not in ENERGY_OBSERVABLES:
                raise ValueError(
                    f"unknown energy {key!r}; expected one of {sorted(ENERGY_OBSERVABLES)}"
                )
            _check_shape(f"energies.{key}", values, (n_times,))
        if self.profiles is not None:
            self.profiles.validate(n_times)
        if self.fields is not None:
            self.fields.validate()
        if self.trajectories is not None:
            self.trajectories.validate()
        if self.steps is not None:
            _check_shape("steps", self.steps, (n_times,))
        return self
