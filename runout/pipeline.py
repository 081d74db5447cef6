"""The one job driver body: a validated request -> engine run -> observables -> files.

Used by the CLI (`runout run`), the embedded runner and the Celery task alike. The
engine stays pure numerics; this module translates the public contract into engine
objects, hangs the requested observers on triggers, and assembles result.json.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from api_schemas.request import SimulationRequest
from api_schemas.result import RunResult
from engine import psd as psd_mod
from engine.column import Channel, ColumnScene, SettlingCriterion, Trigger, prepare_column, run_collapse
from engine.contact_law import ContactLaw, FrictionSpring
from engine.errors import Cancelled, SimulationFailed
from engine.observables import coarse_grain, peaks, profiles, runout
from engine.observables.energy import kinetic_energy_j, potential_energy_j, sphere_inertia_kg_m2
from engine.simulation import ChunkReport, Simulation, Snapshot, features_of
from engine.timestep import ContactTiming, check_time_step, contact_timing

from .record import FieldSeries, ProfileSeries, RunRecord, TrajectorySeries

__all__ = ["Cancelled", "SimulationFailed", "Progress", "Plan", "plan", "run_request", "warm_up"]

# Overlap (relative to the smaller radius) above which a result carries a physics warning:
# the contact is soft for the load and the column compresses visibly.
SOFT_CONTACT_WARNING_RATIO = 0.10
# Expected settling duration used only for progress before the criterion is met.
SETTLING_GUESS_S = 0.8
# Progress callbacks are rate-limited to one per this many seconds of wall time.
PROGRESS_INTERVAL_S = 0.25


@dataclass(frozen=True)
class Progress:
    fraction: float
    simulated_time_s: float
    end_time_s: float
    steps: int
    wall_time_s: float
    eta_s: float | None
    phase: str  # "settling" | "collapse"


@dataclass(frozen=True)
class Plan:
    """What a request will run, known before anything runs (for validation and limits)."""

    particle_count: int
    timing: ContactTiming
    dt_s: float
    dt_fraction_of_tc: float
    collapse_steps: int
    settling_steps_max: int
    runs: int  # main + companion + ensemble members

    @property
    def particle_steps_estimate(self) -> int:
        settle = int(SETTLING_GUESS_S / self.dt_s)
        return self.runs * self.particle_count * (self.collapse_steps + settle)

    @property
    def particle_steps_max(self) -> int:
        return self.runs * self.particle_count * (self.collapse_steps + self.settling_steps_max)


def engine_law(block) -> ContactLaw:
    """api_schemas ContactLaw -> engine ContactLaw (a null mode is off)."""

    def spring(b) -> FrictionSpring:
        return FrictionSpring() if b is None else FrictionSpring(b.stiffness_n_m, b.damping_n_s_m, b.friction)

    return ContactLaw(block.normal.stiffness_n_m, block.normal.damping_n_s_m,
                      spring(block.tangential), spring(block.rolling), spring(block.torsion))


def scene_laws(request: SimulationRequest) -> tuple[ContactLaw, ContactLaw | None]:
    """The particle law and the wall override (None: walls use the particle law, as the seed)."""
    contact = request.scene.contact
    return engine_law(contact), (engine_law(contact.walls) if contact.walls is not None else None)


def engine_psd(block) -> psd_mod.Monodisperse | psd_mod.TablePSD:
    if block.kind == "monodisperse":
        return psd_mod.Monodisperse(block.radius_m)
    return psd_mod.TablePSD(np.array(block.radius_m), np.array(block.cumulative_fraction), block.basis)


def particle_count(request: SimulationRequest) -> int:
    p = request.scene.particles
    if p.count is not None:
        return int(p.count)
    return psd_mod.count_for_total_mass(engine_psd(p.psd), p.total_mass_kg,
                                        request.scene.material.density_kg_m3)


def plan(request: SimulationRequest, dt_scale: float = 1.0) -> Plan:
    """Derive dt and the cost; raises engine.timestep.TimeStepTooLarge for an unstable dt."""
    scene = request.scene
    stats = psd_mod.psd_statistics(engine_psd(scene.particles.psd))
    law, wall_law = scene_laws(request)
    timing = contact_timing(law, wall_law, stats.min_radius_m, scene.material.density_kg_m3,
                            max_radius_m=stats.max_radius_m)
    run = request.run
    if run.dt_s is not None:
        dt = run.dt_s * dt_scale
    else:
        dt = run.dt_fraction_of_tc * timing.reference_time_s * dt_scale
    check_time_step(dt, timing)
    runs = 1 + int(run.companion_run) + len(run.seeds)
    return Plan(particle_count(request), timing, dt, dt / timing.reference_time_s,
                int(math.ceil(run.end_time_s / dt)), int(math.ceil(run.settling.max_time_s / dt)),
                runs)


def warm_up() -> float:
    """Compile (or load from cache) the seed law's kernels and every observable; seconds spent.

    Workers call this at start so the first job does not pay for compilation. Other
    kernel variants (scenes without some friction mode) load on first use.
    """
    t0 = time.perf_counter()
    with _null_dir() as out:
        run_request(_tiny_request(), out, write_files=False)
    return time.perf_counter() - t0


def _tiny_request() -> SimulationRequest:
    return SimulationRequest.model_validate({
        "scene": {"channel": {"length_m": 0.2, "width_m": 0.05, "height_m": 0.1, "reservoir_length_m": 0.05},
                  "material": {"density_kg_m3": 2000},
                  "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.005}, "count": 8},
                  "contact": {"normal": {"stiffness_n_m": 2e4, "damping_n_s_m": 0.5},
                              "tangential": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.5},
                              "rolling": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.05},
                              "torsion": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.1, "friction": 0.05}},
                  "gravity_m_s2": 9.81},
        "run": {"end_time_s": 0.002, "output_interval_s": 0.001, "seed": 1,
                "settling": {"min_time_s": 0.001, "max_time_s": 0.002}},
        "outputs": ["runout", "profiles", "fields", "peaks"],
    })


class _null_dir:
    def __enter__(self) -> Path:
        import tempfile
        self._tmp = tempfile.TemporaryDirectory()
        return Path(self._tmp.name)

    def __exit__(self, *exc) -> None:
        self._tmp.cleanup()


# --- observers ----------------------------------------------------------------------


class Observers:
    """Collects, at output triggers, exactly what the request asked for."""

    def __init__(self, request: SimulationRequest, sim: Simulation, channel: Channel, fields_needed: bool):
        self.request = request
        self.sim = sim
        self.channel = channel
        self.mass_fraction = request.observables.runout.mass_fraction
        self.times: list[float] = []
        self.steps: list[int] = []
        self.runout: list[float] = []
        self.front: list[float] = []
        self.furthest: list[float] = []
        self.energy: dict[str, list[float]] = {"kinetic_j": [], "potential_j": [], "elastic_j": []}
        self.want_profiles = "profiles" in request.outputs
        self.fields_needed = fields_needed
        self.profile_heights: list[np.ndarray] = []
        r_max = float(sim.rad.max())
        if self.want_profiles:
            width = request.profile_bin_width_m()
            self.y_edges = np.arange(0.0, channel.length_m + 0.5 * width, width)
            if self.y_edges[-1] < channel.length_m:
                self.y_edges = np.append(self.y_edges, channel.length_m)
        if fields_needed:
            grid = request.field_grid()
            self.grid = grid
            self.field_y, self.field_z = coarse_grain.default_grid(channel.length_m, channel.height_m,
                                                                    grid.spacing_m)
            self.fields: dict[str, list[np.ndarray]] = {"density": [], "vy": [], "vz": []}
        self.contact_tol = 0.05 * r_max
        self.inertia = sphere_inertia_kg_m2(sim.mass, sim.rad)
        self.traj: dict[str, list] = {"step": [], "time": [], "pos": [], "vel": [], "omg": []}

    def output(self, snap: Snapshot) -> None:
        self.times.append(snap.time_s)
        self.steps.append(snap.step)
        self.runout.append(runout.mass_quantile_runout(snap.position_m, snap.radius_m, snap.mass_kg,
                                                       self.mass_fraction))
        self.front.append(runout.connected_front(snap.position_m, snap.radius_m, self.contact_tol))
        self.furthest.append(runout.furthest_surface(snap.position_m, snap.radius_m))
        g = self.sim.gravity_m_s2
        self.energy["kinetic_j"].append(kinetic_energy_j(snap.mass_kg, snap.velocity_m_s, self.inertia,
                                                         snap.angular_velocity_rad_s))
        self.energy["potential_j"].append(potential_energy_j(snap.mass_kg, snap.position_m[:, 2], g))
        self.energy["elastic_j"].append(self.sim.elastic_energy_j())
        if self.want_profiles:
            self.profile_heights.append(profiles.free_surface_profile(
                snap.position_m, snap.radius_m, self.y_edges, self.channel.width_m))
        if self.fields_needed:
            f = coarse_grain.gaussian_fields(snap.position_m, snap.velocity_m_s, snap.mass_kg,
                                             self.field_y, self.field_z, self.channel.width_m,
                                             self.grid.kernel_width_m, self.grid.cutoff_multiple)
            self.fields["density"].append(f.density_kg_m3)
            self.fields["vy"].append(f.vy_m_s)
            self.fields["vz"].append(f.vz_m_s)

    def trajectory(self, snap: Snapshot) -> None:
        for key, value in (("step", snap.step), ("time", snap.time_s), ("pos", snap.position_m),
                           ("vel", snap.velocity_m_s), ("omg", snap.angular_velocity_rad_s)):
            self.traj[key].append(value)

    # -- derived ------------------------------------------------------------------------
    def field_series(self) -> FieldSeries:
        return FieldSeries(self.field_y, self.field_z, np.array(self.times),
                           np.array(self.fields["density"]), np.array(self.fields["vy"]),
                           np.array(self.fields["vz"]))

    def peak_table(self, density_kg_m3: float) -> dict:
        fs = self.field_series()
        return peaks.peak_table(fs.times_s, fs.y_m, fs.z_m, fs.vy_m_s, fs.vz_m_s, fs.density_kg_m3,
                                peaks.bulk_density_threshold_kg_m3(density_kg_m3))


# --- one engine run -----------------------------------------------------------------


@dataclass
class Outcome:
    observers: Observers
    sim: Simulation
    settling: object
    height_m: float
    aspect_ratio: float
    settled_overlap_ratio: float
    settling_steps: int
    peaks: dict | None
    radii: np.ndarray
    energy: dict  # balance since the release: at_release_j, final_{kinetic,potential,elastic,dissipated,total}_j


def simulate(request: SimulationRequest, the_plan: Plan, seed: int, *, outputs_stored: bool,
             on_chunk: Callable[[ChunkReport, str], None] | None = None,
             should_cancel: Callable[[], bool] | None = None) -> Outcome:
    """Fill, settle, release and collapse one column; observers as the request asks."""
    sc = request.scene
    channel = Channel(sc.channel.length_m, sc.channel.width_m, sc.channel.height_m,
                      sc.channel.reservoir_length_m)
    rng = np.random.default_rng(seed)
    radii = psd_mod.sample_radii(engine_psd(sc.particles.psd), the_plan.particle_count, rng)
    law, wall_law = scene_laws(request)
    scene = ColumnScene(channel, radii, sc.material.density_kg_m3, law, the_plan.dt_s,
                        wall_law=wall_law, gravity_m_s2=sc.gravity_m_s2)
    st = request.run.settling
    criterion = SettlingCriterion(st.kinetic_energy_ratio, st.min_time_s, st.max_time_s)

    def chunk(phase):
        return (lambda report: on_chunk(report, phase)) if on_chunk else None

    column = prepare_column(scene, seed, criterion, frictionless_settling=(st.friction == "off"),
                            on_chunk=chunk("settling"), should_cancel=should_cancel)
    settling_steps = column.sim.steps
    column.sim.reset_overlap_record()
    fields_needed = request.computes_fields
    obs = Observers(request, column.sim, channel, fields_needed)
    triggers = [Trigger(request.run.output_interval_s, obs.output)]
    traj_interval = request.trajectory_interval_s() if outputs_stored else None
    if traj_interval is not None:
        triggers.append(Trigger(traj_interval, obs.trajectory))
    sim = column.sim
    released = sim.kinetic_energy_j() + sim.potential_energy_j() + sim.elastic_energy_j()
    run_collapse(column, channel, request.run.end_time_s, triggers, on_chunk=chunk("collapse"),
                 should_cancel=should_cancel)
    energy = {"at_release_j": released, **{f"final_{k}": v for k, v in sim.energy_terms().items()}}
    wants_table = "peaks" in request.outputs or ("fields" in request.outputs and outputs_stored)
    table = obs.peak_table(sc.material.density_kg_m3) if wants_table else None
    return Outcome(obs, sim, column.settling, column.height_m, column.aspect_ratio,
                   column.max_overlap_ratio, settling_steps, table, sim.rad.copy(), energy)


# --- the job ------------------------------------------------------------------------


def run_request(
    request: SimulationRequest,
    out_dir: Path,
    *,
    progress: Callable[[Progress], None] | None = None,
    should_cancel: Callable[[], bool] | None = None,
    write_files: bool = True,
    prior_study: tuple[str, dict] | None = None,
) -> dict:
    """Run the request (plus companion/ensemble runs it asks for), write files, return summary.

    prior_study: (label, study.json) of a finished study of the same scene
    (runout.study.scene_fingerprint); the level matching this dt gives error estimates.
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    the_plan = plan(request)
    compile_s = _load_kernels(request)
    seeds = request.run.all_seeds
    jobs = [("main", seeds[0], the_plan)]
    if request.run.companion_run:
        jobs.append(("companion", seeds[0], plan(request, dt_scale=2.0)))
    jobs += [("ensemble", s, the_plan) for s in seeds[1:]]
    total_steps = sum(p.collapse_steps + int(SETTLING_GUESS_S / p.dt_s) for _, _, p in jobs)
    done_before = [0]
    stepping_wall = [0.0]
    last_report = [-math.inf]

    def on_chunk(report: ChunkReport, phase: str) -> None:
        now = time.monotonic()
        if progress is None or now - last_report[0] < PROGRESS_INTERVAL_S:
            return
        last_report[0] = now
        steps = done_before[0] + report.steps
        wall = stepping_wall[0] + report.wall_time_s
        est_total = max(total_steps, steps + 1)
        rate = steps / wall if wall > 0 else 0.0  # cumulative average: no jitter
        eta = (est_total - steps) / rate if rate > 0 else None
        sim_t = report.time_s  # settling counts from the fill, collapse from the release
        progress(Progress(min(steps / est_total, 0.999), sim_t, request.run.end_time_s, steps, wall,
                          eta, phase))

    outcomes: dict[str, list[Outcome]] = {"main": [], "companion": [], "ensemble": []}
    for kind, seed, p in jobs:
        outcome = simulate(request, p, seed, outputs_stored=(kind == "main"), on_chunk=on_chunk,
                           should_cancel=should_cancel)
        outcomes[kind].append(outcome)
        done_before[0] += outcome.sim.steps
        stepping_wall[0] += outcome.sim.stepping_wall_s
    main = outcomes["main"][0]
    summary = _summary(request, the_plan, main, outcomes, compile_s, prior_study,
                       wall_s=time.perf_counter() - t_start, stepping_wall_s=stepping_wall[0],
                       total_particle_steps=sum(o.sim.steps * o.sim.particle_count
                                                for v in outcomes.values() for o in v))
    RunResult.model_validate(summary)  # the contract holds before anything is written
    record = _record(request, main, summary)
    if write_files:
        from .writers import write_all

        write_all(record, out_dir)
        summary = record.summary
    if progress is not None:
        progress(Progress(1.0, request.run.end_time_s, request.run.end_time_s, done_before[0],
                          stepping_wall[0], 0.0, "collapse"))
    return summary


def _load_kernels(request: SimulationRequest) -> float:
    """Time to load (or compile) this scene's kernels and the observables: cost.compile_time_s."""
    from engine.kernels import load_variant

    law, wall_law = scene_laws(request)
    t0 = time.perf_counter()
    load_variant(features_of(law, wall_law))
    _touch_observables()
    return time.perf_counter() - t0


def _touch_observables() -> None:
    """Call each numba observable once on two particles so its machine code is loaded."""
    pos = np.array([[0.01, 0.01, 0.01], [0.01, 0.03, 0.01]])
    rad = np.array([0.01, 0.01])
    mass = np.ones(2)
    runout.connected_front(pos, rad, 1e-3)
    profiles.free_surface_profile(pos, rad, np.array([0.0, 0.02, 0.04]), 0.02)
    grid = np.linspace(0.0, 0.05, 6)
    coarse_grain.gaussian_fields(pos, np.zeros((2, 3)), mass, grid, grid, 0.02, 0.01)


def _record(request: SimulationRequest, main: Outcome, summary: dict) -> RunRecord:
    obs = main.observers
    prof = (ProfileSeries(0.5 * (obs.y_edges[1:] + obs.y_edges[:-1]), np.array(obs.profile_heights))
            if obs.want_profiles else None)
    fields = obs.field_series() if "fields" in request.outputs else None
    traj = None
    if obs.traj["step"]:
        traj = TrajectorySeries(np.array(obs.traj["step"]), np.array(obs.traj["time"]),
                                np.array(obs.traj["pos"]), np.array(obs.traj["vel"]),
                                np.array(obs.traj["omg"]), main.sim.rad.copy(), main.sim.mass.copy())
    return RunRecord(
        request=request.as_json(), summary=summary, times_s=np.array(obs.times),
        runout_m=np.array(obs.runout), front_m=np.array(obs.front), furthest_m=np.array(obs.furthest),
        energies={k: np.array(v) for k, v in obs.energy.items()},
        profiles=prof, fields=fields, trajectories=traj,
        steps=np.array(obs.steps, dtype=np.int64), peaks=main.peaks).validate()


def _energy_block(main: Outcome, gravity_m_s2: float) -> dict:
    """Kinetic + gravitational + elastic + dissipated since the release, and how well it closes.

    The balance error is relative to M g H, the energy the collapse can release.
    """
    e = main.energy
    scale = float(main.sim.mass.sum()) * gravity_m_s2 * main.height_m
    return {"at_release_j": e["at_release_j"], "final_kinetic_j": e["final_kinetic_j"],
            "final_potential_j": e["final_potential_j"], "final_elastic_j": e["final_elastic_j"],
            "dissipated_j": e["final_dissipated_j"],
            "balance_error_ratio": abs(e["final_total_j"] - e["at_release_j"]) / scale if scale > 0 else 0.0}


def _spread(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) >= 2 else None


def _accuracy(the_plan: Plan, main: Outcome, outcomes: dict, prior_study=None) -> dict:
    """Error estimates only from runs that were made (here or in a study); never invented."""
    estimates: dict[str, dict] = {}
    notes = []
    if prior_study is not None:
        from .study import study_error_estimates

        label, study_result = prior_study
        estimates.update(study_error_estimates(study_result, the_plan.dt_s, label))
        if not estimates:
            notes.append(f"{label} of this scene has no level at dt_s = {the_plan.dt_s:.4g} s")
    comp = outcomes["companion"]
    if comp:
        c = comp[0]
        est = {"method": "companion run at 2 dt (same seed): |L(dt) - L(2 dt)|",
               "runout_m": abs(main.observers.runout[-1] - c.observers.runout[-1])}
        if main.peaks and c.peaks:
            est["peak_vy_m_s"] = abs(main.peaks["vy"]["value_m_s"] - c.peaks["vy"]["value_m_s"])
            est["peak_vz_m_s"] = abs(main.peaks["vz"]["value_m_s"] - c.peaks["vz"]["value_m_s"])
        estimates["time_step"] = est
    ens = [main] + outcomes["ensemble"]
    if len(ens) >= 2:
        est = {"method": f"sample standard deviation over {len(ens)} seeds",
               "seeds": len(ens),
               "runout_m": _spread([o.observers.runout[-1] for o in ens])}
        if all(o.peaks for o in ens):
            est["peak_vy_m_s"] = _spread([o.peaks["vy"]["value_m_s"] for o in ens])
            est["peak_vz_m_s"] = _spread([o.peaks["vz"]["value_m_s"] for o in ens])
        estimates["seed_spread"] = est
    if not estimates:
        notes.append("no error estimate available: ask for run.companion_run (time-step error) or "
                     "run.seeds (packing spread), or run a study (POST /v1/studies)")
    return {"dt_s": the_plan.dt_s, "dt_fraction_of_tc": the_plan.dt_fraction_of_tc,
            "estimates": estimates or None, "note": "; ".join(notes) or None}


def _summary(request, the_plan: Plan, main: Outcome, outcomes, compile_s: float,
             prior_study: tuple[str, dict] | None, *, wall_s: float,
             stepping_wall_s: float, total_particle_steps: int) -> dict:
    sim = main.sim
    sc = request.scene
    obs = main.observers
    stats = psd_mod.sample_statistics(main.radii)
    timing = the_plan.timing
    warnings = []
    if not main.settling.settled:
        warnings.append(
            f"column did not meet the settling criterion within run.settling.max_time_s = "
            f"{main.settling.criterion.max_time_s:g} s (kinetic energy ratio "
            f"{main.settling.kinetic_energy_ratio:.3g}); released anyway")
    if main.height_m > sc.channel.height_m:
        warnings.append(
            f"the settled column (H = {main.height_m:.3f} m) stands above the channel's side walls "
            f"(scene.channel.height_m = {sc.channel.height_m:g} m); the channel has no lid, so this "
            "only matters if the real equipment has one")
    warnings += [w for w in getattr(sim, "warnings", []) if w not in warnings]  # guards' own
    max_overlap = max(main.settled_overlap_ratio, sim.max_overlap_ratio)
    if max_overlap > SOFT_CONTACT_WARNING_RATIO and not any("soft contact" in w for w in warnings):
        warnings.append(
            f"soft contact: the largest overlap reached {100 * max_overlap:.1f}% of the smaller "
            f"radius (above {100 * SOFT_CONTACT_WARNING_RATIO:.0f}%): the contact stiffness is low "
            "for this load, so the column compresses; physics, not numerics")
    summary = {
        "column": {
            "particle_count": sim.particle_count,
            "total_mass_kg": float(sim.mass.sum()),
            "height_m": main.height_m,
            "aspect_ratio": main.aspect_ratio,
            "psd": {"d10_m": stats.d10_m, "d50_m": stats.d50_m, "d60_m": stats.d60_m,
                    "uniformity_coefficient": stats.uniformity_coefficient,
                    "number_mean_radius_m": stats.number_mean_radius_m,
                    "mass_mean_radius_m": stats.mass_mean_radius_m,
                    "min_radius_m": stats.min_radius_m, "max_radius_m": stats.max_radius_m},
            "settling": {"settled": main.settling.settled,
                         "settling_time_s": main.settling.settling_time_s,
                         "kinetic_energy_ratio": main.settling.kinetic_energy_ratio,
                         "criterion": {"kinetic_energy_ratio": main.settling.criterion.kinetic_energy_ratio,
                                       "min_time_s": main.settling.criterion.min_time_s,
                                       "max_time_s": main.settling.criterion.max_time_s,
                                       "friction": request.run.settling.friction},
                         "fill_method": "random sequential addition in the closed reservoir, "
                                        "largest first, seeded (engine/fill.py); settled with "
                                        + ("the scene's contact law" if request.run.settling.friction == "scene"
                                           else "friction off, switched on at release")},
            "settled_max_overlap_ratio": main.settled_overlap_ratio,
        },
        "contact": {
            "collision_time_s": timing.collision_time_s if math.isfinite(timing.collision_time_s) else None,
            "restitution": timing.restitution,
            "limiting_contact": timing.limiting_contact,
            "stable_dt_s": timing.stable_dt_s,
            "limiting_mode": timing.limiting_mode.name,
        },
        "numerics": {
            "dt_s": the_plan.dt_s,
            "dt_fraction_of_tc": the_plan.dt_fraction_of_tc,
            "steps": sim.steps,
            "settling_steps": main.settling_steps,
            "collapse_steps": sim.steps - main.settling_steps,
            "max_overlap_ratio": max_overlap,
            "neighbour_rebuilds": sim.rebuilds,
            "energy": _energy_block(main, sc.gravity_m_s2),
            "integrator": "velocity Verlet (kick-drift-kick), dashpots at the half-step velocity",
            "kernel_variant": sim.features.tag,
        },
        "runout": {
            "final_m": obs.runout[-1],
            "time_s": list(map(float, obs.times)),
            "length_m": list(map(float, obs.runout)),
            "mass_fraction": obs.mass_fraction,
            "front_final_m": obs.front[-1],
            "furthest_final_m": obs.furthest[-1],
            "definition": "front surface y + r of the particle at which the cumulative mass, "
                          "sorted by y + r from the back wall, reaches mass_fraction",
        },
    }
    if obs.want_profiles:
        y_c = 0.5 * (obs.y_edges[1:] + obs.y_edges[:-1])
        final = obs.profile_heights[-1]
        summary["profiles"] = {
            "deposit_height_at_back_wall_m": profiles.deposit_height_at_back_wall(
                sim.pos, sim.rad, sc.channel.width_m),
            "final_slope_angle_deg": profiles.slope_angle_deg(y_c, final, 0.0, obs.runout[-1]),
            "bin_width_m": float(obs.y_edges[1] - obs.y_edges[0]),
        }
    if "peaks" in request.outputs:
        summary["peaks"] = main.peaks
    summary["cost"] = {
        "wall_time_s": wall_s,
        "particle_steps": int(total_particle_steps),
        "particle_steps_per_s": total_particle_steps / stepping_wall_s if stepping_wall_s > 0 else None,
        "compile_time_s": compile_s,
        "stepping_wall_time_s": stepping_wall_s,
        "runs": the_plan.runs,
    }
    summary["accuracy"] = _accuracy(the_plan, main, outcomes, prior_study)
    summary["warnings"] = warnings
    return summary
