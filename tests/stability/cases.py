"""The extreme-case matrix: one case = contact law x geometry x impact x time step.

Shared by tests/stability/test_extreme_matrix.py (small) and
benchmarks/bench_stability.py (full size). A case ends in exactly one of three ways:

- "ran": finished with every bound below holding (checked here again, independently of
  the guards): all state finite, no particle beyond a wall by more than half its radius,
  largest overlap < FAIL_OVERLAP_RATIO, energy rise above its running minimum within the
  guard's tolerance (engine.guards.energy_tolerance_ratio: 2% + (omega_max dt)^2 / 2 of
  the energy scale M g H + E_kin,0);
- "refused": engine.timestep.TimeStepTooLarge before any step;
- "failed": engine.errors.SimulationFailed from a guard, with a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine.column import Channel, ColumnScene, SettlingCriterion, prepare_column, run_collapse
from engine.contact_law import ContactLaw, FrictionSpring, critical_damping_n_s_m, sphere_mass_kg
from engine.errors import SimulationFailed
from engine.guards import FAIL_OVERLAP_RATIO, DOMAIN_TOLERANCE, make_guards
from engine.simulation import Simulation
from engine.timestep import TimeStepTooLarge, check_time_step, contact_timing
from engine.walls import channel_walls

DENSITY = 2000.0
BOX = Channel(length_m=0.2, width_m=0.1, height_m=0.3, reservoir_length_m=0.1)


@dataclass(frozen=True)
class Case:
    scene: str  # "one" (onto the floor), "two" (head-on, no gravity), "column"
    kn: float = 2e4  # N/m
    zeta: float = 0.03  # gamma_n as a multiple of critical for the lightest pair
    mu_t: float = 0.5
    rolling: bool = True
    torsion: bool = True
    size_ratio: float = 1.0
    speed_m_s: float = 1.0
    dt_fraction: float | None = 1 / 50  # of the reference time (t_c); None: dt_over_allowed
    dt_over_allowed: float | None = None  # dt as a multiple of the largest allowed dt
    force_dt: bool = False  # skip the refusal, to see what the guards do
    radius_m: float = 0.005
    particles: int = 24  # column only
    channel: Channel = BOX
    duration_s: float | None = None  # default: a few contact times after the impact

    @property
    def label(self) -> str:
        dt = (f"dt=tc/{1 / self.dt_fraction:g}" if self.dt_fraction is not None
              else f"dt={self.dt_over_allowed:g}x_allowed")
        return (f"{self.scene}-kn{self.kn:.0e}-z{self.zeta:g}-mu{self.mu_t:g}"
                f"-{'R' if self.rolling else 'r'}{'O' if self.torsion else 'o'}"
                f"-s{self.size_ratio:g}-v{self.speed_m_s:g}-{dt}{'-forced' if self.force_dt else ''}")


@dataclass
class Outcome:
    status: str  # "ran" | "refused" | "failed"
    reason: str = ""
    quantity: str | None = None
    dt_s: float = math.nan
    steps: int = 0
    energy_error_ratio: float = math.nan  # largest rise above the running minimum / scale
    energy_tolerance_ratio: float = math.nan
    max_overlap_ratio: float = math.nan
    warnings: list[str] = field(default_factory=list)


def case_law(case: Case) -> ContactLaw:
    """The seed-like law scaled to k_n: k_t = k_r = k_o = k_n / 10, light friction dashpots."""
    m_eff = 0.5 * float(sphere_mass_kg(case.radius_m, DENSITY))
    gn = case.zeta * critical_damping_n_s_m(case.kn, m_eff)
    kt = case.kn / 10
    g_small = 0.2 * gn / 10  # proportional to the normal dashpot, like Table 1 (0.1 vs 0.5)
    return ContactLaw(case.kn, gn, FrictionSpring(kt, g_small, case.mu_t),
                      FrictionSpring(kt, g_small, 0.05 if case.rolling else 0.0),
                      FrictionSpring(kt, g_small, 0.05 if case.torsion else 0.0))


def case_radii(case: Case, rng: np.random.Generator) -> np.ndarray:
    r = case.radius_m
    if case.scene == "one":
        return np.array([r])
    if case.scene == "two":
        return np.array([r, case.size_ratio * r])
    radii = rng.uniform(r, case.size_ratio * r, case.particles)
    radii[0], radii[-1] = r, case.size_ratio * r  # both ends of the range present
    return radii


def _particle_scene(case: Case, rad: np.ndarray, law: ContactLaw, dt: float) -> Simulation:
    ch = case.channel
    walls = channel_walls(ch.length_m, ch.width_m, ch.reservoir_length_m)
    walls = [w for w in walls if w.name != "gate"]
    x = 0.5 * ch.width_m
    if case.scene == "one":  # 0.5 r above the floor, oblique impact with spin
        pos = np.array([[x, 0.5 * ch.length_m, 1.5 * rad[0]]])
        vel = np.array([[0.0, 0.5 * case.speed_m_s, -case.speed_m_s]])
        omg = np.array([[0.0, 0.0, case.speed_m_s / rad[0]]])
        return Simulation(pos, rad, DENSITY, law, walls, dt, velocity_m_s=vel,
                          angular_velocity_rad_s=omg)
    z = rad.max() + 0.01  # "two": head-on along y, no gravity, a gap of 0.5 r_min
    y0 = 0.5 * ch.length_m
    pos = np.array([[x, y0 - rad[0] - 0.25 * rad[0], z], [x, y0 + rad[1] + 0.25 * rad[0], z]])
    vel = np.array([[0.0, 0.5 * case.speed_m_s, 0.0], [0.0, -0.5 * case.speed_m_s, 0.0]])
    omg = np.array([[case.speed_m_s / rad[0], 0.0, 0.0], [0.0, 0.0, 0.0]])
    return Simulation(pos, rad, DENSITY, law, walls, dt, velocity_m_s=vel,
                      angular_velocity_rad_s=omg, gravity_m_s2=0.0)


def _verify(sim: Simulation, case: Case, out: Outcome) -> None:
    """The bounds of a successful run, checked from the final state and the energy log."""
    assert np.isfinite(sim.pos).all() and np.isfinite(sim.vel).all() and np.isfinite(sim.omg).all()
    ch, slack = case.channel, DOMAIN_TOLERANCE * sim.rad
    p = sim.pos
    assert (p[:, 0] >= -slack).all() and (p[:, 0] <= ch.width_m + slack).all()
    assert (p[:, 1] >= -slack).all() and (p[:, 1] <= ch.length_m + slack).all()
    assert (p[:, 2] >= -slack).all()
    worst, allowed = 0.0, 0.0
    for phase in energy_phases(sim.energy_log):
        totals = np.array([e["total_j"] for e in phase])
        ratio = float(np.max(totals - np.minimum.accumulate(totals))) / phase[0]["energy_scale_j"]
        if ratio >= worst:
            worst, allowed = ratio, phase[0]["energy_tolerance_ratio"]
        assert ratio <= phase[0]["energy_tolerance_ratio"]
    out.energy_error_ratio, out.energy_tolerance_ratio = worst, allowed
    assert sim.max_overlap_ratio < FAIL_OVERLAP_RATIO


def energy_phases(log: list[dict]) -> list[list[dict]]:
    """Split sim.energy_log at each guard's start (settling, collapse)."""
    phases: list[list[dict]] = []
    for entry in log:
        if entry.get("phase_start") or not phases:
            phases.append([])
        phases[-1].append(entry)
    return phases


def run_case(case: Case, seed: int = 0, chunk_wall_s: float = 0.02) -> Outcome:
    """Run one case to its end and classify it (see the module docstring)."""
    rng = np.random.default_rng(seed)
    law = case_law(case)
    rad = case_radii(case, rng)
    timing = contact_timing(law, None, float(rad.min()), DENSITY, max_radius_m=float(rad.max()))
    if case.dt_fraction is not None:
        dt = case.dt_fraction * timing.reference_time_s
    else:
        dt = case.dt_over_allowed * 0.4 * timing.stable_dt_s  # 0.4: engine.timestep.PACKING_SAFETY
    out = Outcome("ran", dt_s=dt)
    try:
        check_time_step(dt, timing)
    except TimeStepTooLarge as exc:
        if not case.force_dt:
            out.status, out.reason = "refused", str(exc)
            return out
    sim = None
    try:
        if case.scene == "column":
            scene = ColumnScene(case.channel, rad, DENSITY, law, dt)
            column = prepare_column(scene, seed, SettlingCriterion(min_time_s=0.05, max_time_s=0.15))
            sim = column.sim
            run_collapse(column, case.channel, case.duration_s or 0.1)
        else:
            sim = _particle_scene(case, rad, law, dt)
            guards = make_guards(case.channel, sim=sim)
            approach_s = 0.25 * rad.min() / max(case.speed_m_s, 1e-3)
            duration = case.duration_s or approach_s + 20 * timing.reference_time_s
            sim.run(int(math.ceil(duration / dt)), chunk_wall_s=chunk_wall_s, check=guards)
            guards(sim)  # a final check after the last chunk
    except SimulationFailed as exc:
        out.status, out.reason, out.quantity = "failed", exc.reason, exc.quantity
        out.steps = sim.steps if sim is not None else 0
        out.max_overlap_ratio = sim.max_overlap_ratio if sim is not None else math.nan
        out.warnings = list(getattr(sim, "warnings", []) or [])
        return out
    out.steps = sim.steps
    out.max_overlap_ratio = sim.max_overlap_ratio
    out.warnings = list(getattr(sim, "warnings", []) or [])
    _verify(sim, case, out)
    return out
