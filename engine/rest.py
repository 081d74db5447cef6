"""When the deposit is at rest: the criterion that may end a collapse before its end time.

Pure numerics on the particle state. `bulk_state` measures one instant; a `RestMonitor`
keeps the checks of the last window and says when the criterion holds. At rest means all
three of:

- **the bulk is still**: at every check of the last `window_s`, the kinetic energy
  (translational + rotational) of the deposit's connected mass K_b is below
  `kinetic_energy_ratio` x M_b g d_mean, with M_b that mass and d_mean the number-mean
  diameter of all grains (the settling criterion's scale, per unit of bulk mass). The
  connected mass is the cluster in contact with the deposit at the back wall
  (`observables.runout.connected_mask`, the same tolerance as the front). Grains that have
  left it, rolling or bouncing ahead, do not count, so a few strays cannot keep a run
  going;
- **the answer is firm**: over the same window the run-out L (the mass quantile) and the
  front of the connected mass each changed by at most `runout_tolerance_ratio` x d_mean;
- **the column had time to fail**: t >= `min_time_factor` x sqrt(H/g) (H the settled
  column's height) and t >= `window_s`, so a column that has not started to move (jammed,
  or just released) is not declared at rest at t = 0. Granular columns stop after about
  3 sqrt(H/g) at the earliest (Lube et al. 2005; Lajeunesse et al. 2005).

Checks run about every `check_interval_s` from the release (t = 0 included), at every
output step and evenly between outputs (`check_steps`), so that a stop between two outputs
adds a last frame about one check interval after the previous one, never a near-duplicate.
docs/accuracy.md gives the measurements behind the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .observables.energy import sphere_inertia_kg_m2
from .observables.runout import connected_mask, mass_quantile_runout

#: Contact tolerance of the connected mass, as a fraction of the largest radius (the
#: front observable's value, runout.observers).
CONTACT_TOLERANCE_RATIO = 0.05


@dataclass(frozen=True)
class RestCriterion:
    """The at-rest criterion's parameters (the request's run.rest; defaults documented there)."""

    kinetic_energy_ratio: float = 1e-3
    runout_tolerance_ratio: float = 0.05
    window_s: float = 0.2
    min_time_factor: float = 3.0
    check_interval_s: float = 0.01
    mass_fraction: float = 0.95  # of the run-out L (observables.runout.mass_fraction)


@dataclass(frozen=True)
class BulkState:
    """One check: the deposit's connected mass and the run-out, at time_s since release."""

    time_s: float
    kinetic_energy_ratio: float  # K_b / (M_b g d_mean)
    bulk_mass_fraction: float  # M_b / M
    runout_m: float
    front_m: float


@dataclass(frozen=True)
class RestStatus:
    """The criterion at one check, with the figures it was decided on."""

    at_rest: bool
    time_s: float  # of the check
    min_time_s: float  # max(min_time_factor sqrt(H/g), window_s)
    runout_tolerance_m: float
    window_covered_s: float  # time spanned by the checks in the window (>= window_s once full)
    max_kinetic_energy_ratio: float  # largest bulk K ratio over the window
    runout_change_m: float  # max - min of L over the window
    front_change_m: float  # max - min of the connected front over the window
    bulk_state: BulkState  # this check's own figures
    first_met_at_s: float | None  # first check at which the criterion held (None: never)


def bulk_state(time_s: float, position_m: np.ndarray, velocity_m_s: np.ndarray,
               angular_velocity_rad_s: np.ndarray, radius_m: np.ndarray, mass_kg: np.ndarray,
               inertia_kg_m2: np.ndarray, *, mass_fraction: float, mean_diameter_m: float,
               gravity_m_s2: float) -> BulkState:
    """Kinetic energy of the connected mass against M_b g d_mean, the run-out and the front."""
    tol = CONTACT_TOLERANCE_RATIO * float(np.max(radius_m))
    bulk = connected_mask(position_m, radius_m, tol)
    m = mass_kg[bulk]
    v2 = np.sum(np.square(velocity_m_s[bulk]), axis=1)
    w2 = np.sum(np.square(angular_velocity_rad_s[bulk]), axis=1)
    kinetic = 0.5 * (float(m @ v2) + float(inertia_kg_m2[bulk] @ w2))
    bulk_mass = float(m.sum())
    scale = bulk_mass * gravity_m_s2 * mean_diameter_m
    front = float(np.max(position_m[bulk, 1] + radius_m[bulk]))
    return BulkState(float(time_s), kinetic / scale if scale > 0 else 0.0,
                     bulk_mass / float(np.sum(mass_kg)),
                     mass_quantile_runout(position_m, radius_m, mass_kg, mass_fraction), front)


def evaluate(window: list[BulkState], criterion: RestCriterion, *, min_time_s: float,
             runout_tolerance_m: float, first_met_at_s: float | None = None) -> RestStatus:
    """The criterion at the last check of `window`: the checks in time order, from the last
    one at or before t - window_s (so that they span the window once there are enough)."""
    now = window[-1]
    eps = 1e-6 * criterion.check_interval_s
    covered = now.time_s - window[0].time_s
    max_ke = max(c.kinetic_energy_ratio for c in window)
    runout = [c.runout_m for c in window]
    front = [c.front_m for c in window]
    d_runout, d_front = max(runout) - min(runout), max(front) - min(front)
    at_rest = (now.time_s >= min_time_s - eps and covered >= criterion.window_s - eps
               and max_ke < criterion.kinetic_energy_ratio
               and d_runout <= runout_tolerance_m and d_front <= runout_tolerance_m)
    if at_rest and first_met_at_s is None:
        first_met_at_s = now.time_s
    return RestStatus(at_rest, now.time_s, min_time_s, runout_tolerance_m, covered, max_ke,
                      d_runout, d_front, now, first_met_at_s)


@dataclass
class RestMonitor:
    """The checks of the last window of one collapse (pickled with a checkpoint)."""

    criterion: RestCriterion
    mean_diameter_m: float
    min_time_s: float
    gravity_m_s2: float
    inertia_kg_m2: np.ndarray
    window: list[BulkState] = field(default_factory=list)
    status: RestStatus | None = None

    @classmethod
    def for_column(cls, criterion: RestCriterion, radius_m: np.ndarray, mass_kg: np.ndarray,
                   height_m: float, gravity_m_s2: float) -> RestMonitor:
        min_time = max(criterion.min_time_factor * math.sqrt(height_m / gravity_m_s2), criterion.window_s)
        return cls(criterion, 2.0 * float(np.mean(radius_m)), min_time, gravity_m_s2,
                   sphere_inertia_kg_m2(mass_kg, radius_m))

    @property
    def runout_tolerance_m(self) -> float:
        return self.criterion.runout_tolerance_ratio * self.mean_diameter_m

    def check(self, time_s: float, position_m, velocity_m_s, angular_velocity_rad_s, radius_m,
              mass_kg) -> RestStatus:
        """Measure this instant, drop checks older than the window, decide."""
        c = self.criterion
        state = bulk_state(time_s, position_m, velocity_m_s, angular_velocity_rad_s, radius_m, mass_kg,
                           self.inertia_kg_m2, mass_fraction=c.mass_fraction,
                           mean_diameter_m=self.mean_diameter_m, gravity_m_s2=self.gravity_m_s2)
        window = self.window + [state]
        # keep the checks since the last one at or before t - window_s: they span the window
        horizon = time_s - c.window_s + 1e-6 * c.check_interval_s
        start = max((i for i, s in enumerate(window) if s.time_s <= horizon), default=0)
        self.window = window[start:]
        first = self.status.first_met_at_s if self.status is not None else None
        self.status = evaluate(self.window, c, min_time_s=self.min_time_s,
                               runout_tolerance_m=self.runout_tolerance_m, first_met_at_s=first)
        return self.status


def check_steps(check_interval_s: float, dt_s: float, total_steps: int,
                anchors: set[int] | None = None) -> set[int]:
    """Steps since release at which the criterion is checked: every anchor (the output
    steps; 0 and the end always) and, between two anchors, as many evenly spaced steps as
    make intervals of about check_interval_s. A stop between outputs is thus never much
    closer to the last output than one check interval, and outputs read evenly.
    """
    period = check_interval_s / dt_s
    marks = sorted(set(anchors or ()) | {0, total_steps})
    steps = set(marks)
    for a, b in zip(marks[:-1], marks[1:]):
        n = max(1, int(round((b - a) / period)))
        steps.update(a + int(round(j * (b - a) / n)) for j in range(1, n))
    return steps
