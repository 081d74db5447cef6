"""The extreme-case matrix: one case = contact law x geometry x impact x time step.

Shared by tests/stability/test_extreme_matrix.py (small) and
benchmarks/bench_stability.py (full size). A case ends in exactly one of three ways:

- "ran": finished with every bound below holding (checked here again, independently of
  the guards): all state finite, no particle beyond a wall by more than half its radius,
  largest overlap < FAIL_OVERLAP_RATIO, energy rise above its running minimum within the
  guard's tolerance (engine.guards.energy_tolerance_ratio: 2% + (omega_max dt)^2 / 2 of
  the energy scale M g H + E_kin,0);
- "refused": engine.timestep.TimeStepTooLarge before any step (or, under Hertz-Mindlin, the
  request contract refusing the law's fields, pydantic.ValidationError);
- "failed": engine.errors.SimulationFailed from a guard, with a reason.

A case runs under the linear law (law="linear": k_n, zeta, mu_t) or under Hertz-Mindlin
(law="hertz_mindlin": E, nu, e, mu_s and optionally the walls' own E, nu, e, mu_s). A Hertz
case takes its laws and its time step by the path a request takes (runout.plan.plan): the
contract's block (api_schemas.scene.Contact), runout.plan.scene_laws, runout.plan.impact_speed_m_s
and engine.timestep.law_timing (the Hertz contact duration at the impact speed, of the smallest
grains, scanning partners up to the largest radius), then dt = dt_fraction x that duration and
engine.timestep.check_time_step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from pydantic import ValidationError

from api_schemas import SimulationRequest
from api_schemas.scene import Contact

from engine.column import Channel, ColumnScene, SettlingCriterion, prepare_column, run_collapse
from engine.contact_law import ContactLaw, FrictionSpring, critical_damping_n_s_m, sphere_mass_kg
from engine.errors import SimulationFailed
from engine.guards import FAIL_OVERLAP_RATIO, DOMAIN_TOLERANCE, make_guards
from engine.simulation import Simulation
from engine.timestep import PACKING_SAFETY, TimeStepTooLarge, check_time_step, contact_timing, law_timing
from engine.walls import channel_walls
from runout.plan import impact_speed_m_s, scene_laws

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
    # -- Hertz-Mindlin (law="hertz_mindlin"): kn, zeta and mu_t are then unused ---------------
    law: str = "linear"  # "linear" | "hertz_mindlin"
    young_pa: float = 1e7  # E of the particles' material
    poisson: float = 0.3  # nu
    restitution: float = 0.5  # e, particle-particle
    mu_s: float = 0.5  # sliding friction, particle-particle
    wall_young_pa: float | None = None  # the walls' material and interaction; None: the particles'
    wall_poisson: float | None = None
    wall_restitution: float | None = None
    wall_mu_s: float | None = None
    impact_speed_m_s: float | None = None  # the speed the dt is analysed at; None: speed_m_s
    # (one, two: the case's impact speed, as a client would give it) or the request's default
    # sqrt(2 g H) of the channel (column)

    @property
    def label(self) -> str:
        dt = (f"dt=tc/{1 / self.dt_fraction:g}" if self.dt_fraction is not None
              else f"dt={self.dt_over_allowed:g}x_allowed")
        if self.law == "hertz_mindlin":
            wall = "".join(f"-w{k}{v:g}" for k, v in (("E", self.wall_young_pa), ("nu", self.wall_poisson),
                                                       ("e", self.wall_restitution), ("mu", self.wall_mu_s))
                           if v is not None)
            v_dt = "" if self.impact_speed_m_s is None else f"-vdt{self.impact_speed_m_s:g}"
            return (f"hm-{self.scene}-E{self.young_pa:.0e}-nu{self.poisson:g}-e{self.restitution:g}"
                    f"-mu{self.mu_s:g}{wall}-{'R' if self.rolling else 'r'}{'O' if self.torsion else 'o'}"
                    f"-s{self.size_ratio:g}-v{self.speed_m_s:g}{v_dt}-{dt}{'-forced' if self.force_dt else ''}")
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
    energy_drift_ratio: float = math.nan  # largest |total - total at the start| / scale (both ways)
    energy_change_ratio: float = math.nan  # (total at the end - at the start) / scale, last phase
    reference_time_s: float = math.nan  # t_c (linear) or the Hertz contact duration
    stable_dt_s: float = math.nan  # single-contact limit of the stiffest mode (timing.stable_dt_s)
    limiting_mode: str = ""


def case_law(case: Case) -> ContactLaw:
    """The seed-like law scaled to k_n: k_t = k_r = k_o = k_n / 10, light friction dashpots."""
    m_eff = 0.5 * float(sphere_mass_kg(case.radius_m, DENSITY))
    gn = case.zeta * critical_damping_n_s_m(case.kn, m_eff)
    kt = case.kn / 10
    g_small = 0.2 * gn / 10  # proportional to the normal dashpot, like Table 1 (0.1 vs 0.5)
    return ContactLaw(case.kn, gn, FrictionSpring(kt, g_small, case.mu_t),
                      FrictionSpring(kt, g_small, 0.05 if case.rolling else 0.0),
                      FrictionSpring(kt, g_small, 0.05 if case.torsion else 0.0))


#: rolling and torsion of a Hertz case (the spring-dashpot-slider of scene.contact.rolling /
#: torsion): the hertz preset's rolling spring (api_schemas.presets.HERTZ_CONTACT)
HERTZ_FRICTION_SPRING = {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.05}


def hertz_contact(case: Case) -> Contact:
    """The case's scene.contact block, validated by the contract (a refused field raises
    pydantic.ValidationError, as the service's 422)."""
    wall = {k: v for k, v in (("young_modulus_pa", case.wall_young_pa), ("poisson_ratio", case.wall_poisson),
                              ("restitution", case.wall_restitution), ("sliding_friction", case.wall_mu_s))
            if v is not None}
    block = {"young_modulus_pa": case.young_pa, "poisson_ratio": case.poisson, "restitution": case.restitution,
             "sliding_friction": case.mu_s}
    if wall:
        block["wall"] = wall
    if case.impact_speed_m_s is not None or case.scene != "column":
        block["impact_speed_m_s"] = case.impact_speed_m_s if case.impact_speed_m_s is not None else case.speed_m_s
    body = {"model": "hertz_mindlin", "hertz_mindlin": block}
    if case.rolling:
        body["rolling"] = dict(HERTZ_FRICTION_SPRING)
    if case.torsion:
        body["torsion"] = dict(HERTZ_FRICTION_SPRING)
    return Contact.model_validate(body)


def _request_like(case: Case, contact: Contact) -> SimpleNamespace:
    """What runout.plan.scene_laws and impact_speed_m_s read of a request."""
    return SimpleNamespace(scene=SimpleNamespace(contact=contact, gravity_m_s2=9.81, channel=case.channel))


def hertz_laws_and_timing(case: Case, rad: np.ndarray):
    """(law, wall law, timing) of a Hertz case, by runout.plan's functions (plan() itself takes a
    whole request and a PSD; these are the calls it makes for the laws and the timing)."""
    request = _request_like(case, hertz_contact(case))
    law, wall_law = scene_laws(request)
    timing = law_timing(law, wall_law, float(rad.min()), DENSITY, max_radius_m=float(rad.max()),
                        impact_speed_m_s=impact_speed_m_s(request))
    return law, wall_law, timing


def glass_request(young_pa: float = 7e10) -> SimulationRequest:
    """A full-size Hertz column (20000 grains of r = 5 mm, 5 s, a 3 m channel; glass: E = 7e10
    Pa, nu = 0.22, e = 0.9): what the service's cost limits refuse at the real modulus
    (service.cost.exceeded_limits, naming the reduced modulus that fits)."""
    return SimulationRequest.model_validate({
        "scene": {
            "channel": {"length_m": 3.0, "width_m": 0.5, "height_m": 1.0, "reservoir_length_m": 0.5},
            "material": {"density_kg_m3": 2500},
            "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.005}, "count": 20000},
            "contact": {"model": "hertz_mindlin",
                        "hertz_mindlin": {"young_modulus_pa": young_pa, "poisson_ratio": 0.22,
                                          "restitution": 0.9, "sliding_friction": 0.4}},
            "gravity_m_s2": 9.81,
        },
        "run": {"end_time_s": 5.0, "output_interval_s": 0.1, "seed": 1},
        "outputs": ["runout"],
    })


def case_radii(case: Case, rng: np.random.Generator) -> np.ndarray:
    r = case.radius_m
    if case.scene == "one":
        return np.array([r])
    if case.scene == "two":
        return np.array([r, case.size_ratio * r])
    radii = rng.uniform(r, case.size_ratio * r, case.particles)
    radii[0], radii[-1] = r, case.size_ratio * r  # both ends of the range present
    return radii


def _particle_scene(case: Case, rad: np.ndarray, law, dt: float, wall_law=None) -> Simulation:
    ch = case.channel
    walls = channel_walls(ch.length_m, ch.width_m, ch.reservoir_length_m)
    walls = [w for w in walls if w.name != "gate"]
    x = 0.5 * ch.width_m
    if case.scene == "one":  # 0.5 r above the floor, oblique impact with spin
        pos = np.array([[x, 0.5 * ch.length_m, 1.5 * rad[0]]])
        vel = np.array([[0.0, 0.5 * case.speed_m_s, -case.speed_m_s]])
        omg = np.array([[0.0, 0.0, case.speed_m_s / rad[0]]])
        return Simulation(pos, rad, DENSITY, law, walls, dt, velocity_m_s=vel,
                          angular_velocity_rad_s=omg, wall_law=wall_law)
    z = rad.max() + 0.01  # "two": head-on along y, no gravity, a gap of 0.5 r_min
    y0 = 0.5 * ch.length_m
    pos = np.array([[x, y0 - rad[0] - 0.25 * rad[0], z], [x, y0 + rad[1] + 0.25 * rad[0], z]])
    vel = np.array([[0.0, 0.5 * case.speed_m_s, 0.0], [0.0, -0.5 * case.speed_m_s, 0.0]])
    omg = np.array([[case.speed_m_s / rad[0], 0.0, 0.0], [0.0, 0.0, 0.0]])
    return Simulation(pos, rad, DENSITY, law, walls, dt, velocity_m_s=vel,
                      angular_velocity_rad_s=omg, gravity_m_s2=0.0, wall_law=wall_law)


def _verify(sim: Simulation, case: Case, out: Outcome) -> None:
    """The bounds of a successful run, checked from the final state and the energy log."""
    assert np.isfinite(sim.pos).all() and np.isfinite(sim.vel).all() and np.isfinite(sim.omg).all()
    ch, slack = case.channel, DOMAIN_TOLERANCE * sim.rad
    p = sim.pos
    assert (p[:, 0] >= -slack).all() and (p[:, 0] <= ch.width_m + slack).all()
    assert (p[:, 1] >= -slack).all() and (p[:, 1] <= ch.length_m + slack).all()
    assert (p[:, 2] >= -slack).all()
    worst, allowed, drift = 0.0, 0.0, 0.0
    for phase in energy_phases(sim.energy_log):
        totals = np.array([e["total_j"] for e in phase])
        drift = max(drift, float(np.max(np.abs(totals - totals[0]))) / phase[0]["energy_scale_j"])
        out.energy_change_ratio = float(totals[-1] - totals[0]) / phase[0]["energy_scale_j"]
        ratio = float(np.max(totals - np.minimum.accumulate(totals))) / phase[0]["energy_scale_j"]
        if ratio >= worst:
            worst, allowed = ratio, phase[0]["energy_tolerance_ratio"]
        assert ratio <= phase[0]["energy_tolerance_ratio"]
    out.energy_error_ratio, out.energy_tolerance_ratio, out.energy_drift_ratio = worst, allowed, drift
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
    rad = case_radii(case, rng)
    wall_law = None
    if case.law == "hertz_mindlin":
        try:
            law, wall_law, timing = hertz_laws_and_timing(case, rad)
        except ValidationError as exc:
            return Outcome("refused", reason=" ".join(str(exc).split()))  # the 422's text, one line
    else:
        law = case_law(case)
        timing = contact_timing(law, None, float(rad.min()), DENSITY, max_radius_m=float(rad.max()))
    if case.dt_fraction is not None:
        dt = case.dt_fraction * timing.reference_time_s
    else:
        dt = case.dt_over_allowed * PACKING_SAFETY * timing.stable_dt_s
    out = Outcome("ran", dt_s=dt, reference_time_s=timing.reference_time_s, stable_dt_s=timing.stable_dt_s,
                  limiting_mode=timing.limiting_mode.name)
    try:
        check_time_step(dt, timing)
    except TimeStepTooLarge as exc:
        if not case.force_dt:
            out.status, out.reason = "refused", str(exc)
            return out
    sim = None
    try:
        if case.scene == "column":
            scene = ColumnScene(case.channel, rad, DENSITY, law, dt, wall_law=wall_law)
            column = prepare_column(scene, seed, SettlingCriterion(min_time_s=0.05, max_time_s=0.15))
            sim = column.sim
            run_collapse(column, case.channel, case.duration_s or 0.1)
        else:
            sim = _particle_scene(case, rad, law, dt, wall_law)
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
