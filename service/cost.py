"""Cost estimate of a request (time, bytes stored, worker memory) and the limits checked
before queueing.

The numbers come from the pipeline's own plan (`runout.plan`: particle count, the time
step from t_c of the lightest contact, steps for the settling and the collapse, and the
number of runs) and its footprint (`runout.footprint`: output frames, grid points,
bytes), so the service refuses exactly what the worker would run. Two times: the
expected wall time (`estimated_wall_time_s`, the expected settling at the measured
throughput, for clients and progress) and a worst-case bound (the longest settling at a
conservative throughput), from which the worker's time limits follow.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from engine.timestep import TimeStepTooLarge
from runout import cores
from runout.footprint import Footprint, footprint
from runout.plan import RequestNotRunnable, plan

from .settings import Settings


@dataclass(frozen=True)
class CostEstimate:
    particles: int
    collision_time_s: float | None  # None when over-damped (no contact time)
    dt_s: float
    simulated_time_s: float  # worst-case settling + collapse, per run
    steps: int  # per run, worst case
    runs: int  # main + companion + ensemble members
    particle_steps: int  # all runs, worst case
    particle_steps_expected: int  # all runs, expected settling
    estimated_wall_time_s: float  # expected: calibrated on measured runs
    upper_bound_wall_time_s: float  # worst case at a conservative throughput
    soft_time_limit_s: float
    hard_time_limit_s: float
    mpi_ranks: int  # the MPI ranks its LAMMPS runs take, 0 where it runs none; > 0 sends it to RUNOUT_MPI_QUEUE
    footprint: Footprint  # bytes stored, worker memory and the counts behind them

    def __getattr__(self, name: str):
        """The footprint's figures read as the estimate's own (estimate.output_bytes)."""
        return getattr(self.__dict__["footprint"], name)

    def as_dict(self) -> dict:
        """The job's `cost`: the estimate, with the footprint's PUBLISHED figures beside it."""
        figures = {k: v for k, v in asdict(self).items() if k != "footprint"}
        return {**figures, **{name: getattr(self.footprint, name) for name in Footprint.PUBLISHED}}


@dataclass(frozen=True)
class LimitExceeded:
    """One limit a request breaks, named by the field that decides it."""

    field: str
    message: str
    value: float
    limit: float


def dt_field(request, exc: TimeStepTooLarge | None = None) -> str:
    """The field whose time step is refused (the settling's own, where exc names it); for an
    over-damped contact, its damping (issue 31: over-damping is a damping problem)."""
    if exc is not None and getattr(exc, "overdamped", False):
        field = damping_field(request, exc.limiting_mode)
        if field is not None:
            return field
    if exc is not None and getattr(exc, "field", None):
        return exc.field
    return "run.dt_s" if request.run.dt_s is not None else "run.dt_fraction_of_tc"


def damping_field(request, mode_name: str) -> str | None:
    """The request field of a contact mode's damping (engine.timestep's mode names:
    "particle-wall normal", "particle-particle sliding+rolling", ...), where the request
    gives it as a raw damping; None otherwise."""
    contact = request.scene.contact
    if contact.law_model != "linear":
        return None
    wall = mode_name.startswith("particle-wall") and contact.walls is not None
    block, path = (contact.walls, "scene.contact.walls") if wall else (contact, "scene.contact")
    kind = mode_name.rsplit(" ", 1)[-1].split("+")[0]  # normal, sliding, rolling or torsion
    name = {"normal": "normal", "sliding": "tangential", "rolling": "rolling", "torsion": "torsion"}.get(kind)
    sub = getattr(block, name, None) if name else None
    if sub is None or getattr(sub, "damping_n_s_m", None) is None:
        return None
    return f"{path}.{name}.damping_n_s_m"


def thread_speed(particle_count: int) -> tuple[float, float]:
    """(expected, worst) speed of a run against the serial kernel on one core, from the
    threads it will step with (runout.cores): the expected one with the measured parallel
    speed-up, the worst one (time limits) with none, since other jobs may hold the other
    cores, but with the threaded kernel's own cost on one thread."""
    threads = cores.engine_threads(particle_count)
    if not cores.threaded_kernel(particle_count, threads):
        return 1.0, 1.0
    return cores.threaded_speed(threads), min(1.0, cores.threaded_speed(1))


#: a particle-step against mesh walls costs up to this much one against planes
#: (docs/benchmarks.md "Mesh walls": 1.15x at 160 triangles to 1.34x at 20,250); every
#: scene kind but the column collapse has mesh walls
MESH_WALL_COST = 1.35


def run_cost_weights(request) -> list[float]:
    """Each planned run's cost per particle-step relative to one of ours (runout.plan.planned_runs'
    order): LAMMPS' runs at runout.engines.lammps.COST_PER_CORE, ours at 1."""
    from runout.engines.lammps import COST_PER_CORE
    from runout.plan import planned_runs, request_of_run

    return [COST_PER_CORE if request_of_run(request, kind).run.engine == "lammps" else 1.0
            for kind, _, _ in planned_runs(request)]


def estimate(request, settings: Settings) -> CostEstimate:
    """Particles, steps, bytes and time limits of a validated SimulationRequest.

    Raises engine.timestep.TimeStepTooLarge for a dt above the stable limit and
    runout.plan.RequestNotRunnable for step or particle counts that cannot run."""
    p = plan(request)
    steps = p.collapse_steps + p.settling_steps_max
    speed, worst_speed = thread_speed(p.particle_count)
    if not getattr(request, "is_column", True):
        speed, worst_speed = speed / MESH_WALL_COST, worst_speed / MESH_WALL_COST
    run = getattr(request, "run", None)
    lammps = run is not None and (getattr(run, "engine", "runout") == "lammps" or getattr(run, "cross_check", False))
    if lammps:
        # LAMMPS' collapse per core, no rank speed-up assumed, for the runs LAMMPS steps; ours at our speed
        # (a cross-check: LAMMPS steps one of its runs, runout.plan.CROSS_CHECK_KINDS)
        weights = run_cost_weights(request)
        mean = sum(weights) / len(weights)
        speed, worst_speed = speed / mean, worst_speed / mean
    bound_s = settings.fixed_cost_s + p.particle_steps_max / (settings.assumed_particle_steps_per_s * worst_speed)
    expected_s = settings.fixed_cost_s + p.particle_steps_estimate / (settings.calibrated_particle_steps_per_s * speed)
    soft_s = min(settings.max_time_limit_s, max(settings.min_time_limit_s, settings.time_limit_factor * bound_s))
    t_c = p.timing.collision_time_s
    return CostEstimate(
        particles=p.particle_count, collision_time_s=t_c if t_c != float("inf") else None, dt_s=p.dt_s,
        simulated_time_s=request.run.settling.max_time_s + request.run.end_time_s, steps=steps, runs=p.runs,
        particle_steps=p.particle_steps_max, particle_steps_expected=p.particle_steps_estimate,
        estimated_wall_time_s=expected_s, upper_bound_wall_time_s=bound_s, soft_time_limit_s=soft_s,
        hard_time_limit_s=soft_s + settings.hard_time_limit_grace_s, mpi_ranks=run.mpi_ranks if lammps else 0,
        footprint=footprint(request, p),
    )


def output_field(request) -> str:
    """The request field that most decides the stored bytes (named by a 422)."""
    if "fields" in request.outputs and request.observables.fields is not None \
            and request.observables.fields.spacing_m is not None:
        return "observables.fields.spacing_m"
    if "particles" in request.outputs:
        return "run.trajectory_interval_s" if request.run.trajectory_interval_s is not None else \
            "run.output_interval_s"
    return "run.output_interval_s"


def memory_field(request) -> str:
    """The request field that most decides the worker's memory."""
    if request.computes_fields and request.observables.fields is not None \
            and request.observables.fields.spacing_m is not None:
        return "observables.fields.spacing_m"
    return "scene.particles.count" if request.scene.particles.count is not None else "scene.particles.total_mass_kg"


def exceeded_limits(request, cost: CostEstimate, settings: Settings) -> list[LimitExceeded]:
    """Every configured limit the request breaks (empty: it may be queued)."""
    count_field = "count" if request.scene.particles.count is not None else "total_mass_kg"
    checks = [
        (f"scene.particles.{count_field}", "particles", cost.particles, settings.max_particles),
        ("run.end_time_s", "simulated time after release (s)", request.run.end_time_s, settings.max_end_time_s),
        (dt_field(request), "time steps per run (worst-case settling + collapse)", cost.steps, settings.max_steps),
        ("scene.particles", "particle-steps (particles x steps x runs)", cost.particle_steps,
         settings.max_particle_steps),
        (output_field(request), "bytes stored (result.h5 uncompressed, ParaView, plots; RUNOUT_MAX_OUTPUT_BYTES)",
         cost.output_bytes, settings.max_output_bytes),
        (memory_field(request), "worker memory in bytes (RUNOUT_MAX_WORKER_MEMORY_BYTES)",
         cost.worker_memory_bytes, settings.max_worker_memory_bytes),
    ]
    exceeded = [
        LimitExceeded(field, f"{what}: estimated {value:.4g}, allowed at most {limit:.4g}", value, limit)
        for field, what, value, limit in checks if value > limit
    ]
    return [_modulus_advice(request, e) if e.field in (dt_field(request), "scene.particles") else e for e in exceeded]


# A Hertz contact lasts t_c ~ E*^(-2/5): a run's steps grow as E^(2/5) at a fixed fraction of it
HERTZ_STEPS_EXPONENT = 0.4


def _modulus_advice(request, exceeded: LimitExceeded) -> LimitExceeded:
    """A step count beyond the limits under Hertz-Mindlin: name the modulus and the reduced
    one that fits, as the field does (a reduced modulus; docs/contact-laws.md says what it changes)."""
    contact = request.scene.contact
    if contact.law_model != "hertz_mindlin" or request.run.dt_s is not None:
        return exceeded
    e = contact.hertz_mindlin.young_modulus_pa
    reduced = e * (exceeded.limit / exceeded.value) ** (1.0 / HERTZ_STEPS_EXPONENT)
    return LimitExceeded(
        "scene.contact.hertz_mindlin.young_modulus_pa",
        f"{exceeded.message}; at E = {e:.4g} Pa a contact lasts too few microseconds for this run to be "
        f"affordable: a reduced modulus of at most {reduced:.3g} Pa fits (the time step grows as E^-2/5). DEM "
        "practice reduces E for flows whose overlaps stay small (below about 1% of the radius): it leaves the "
        "bulk flow and run-out nearly unchanged but lengthens the contacts and slows elastic waves, so impact "
        "forces and stress transmission are not those of the real material (docs/contact-laws.md)",
        exceeded.value, exceeded.limit)


__all__ = ["CostEstimate", "LimitExceeded", "RequestNotRunnable", "TimeStepTooLarge", "dt_field", "estimate",
           "exceeded_limits"]
