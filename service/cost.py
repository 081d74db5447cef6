"""Cost estimate of a request (particles x steps) and the limits checked before queueing.

The numbers come from the pipeline's own plan (`runout.pipeline.plan`: particle count,
the time step from t_c of the lightest contact, steps for the worst-case settling time
plus the collapse, and the number of runs), so the service refuses exactly what the
worker would run. Time limits for the worker follow from the estimate and a
conservative throughput.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from engine.timestep import TimeStepTooLarge
from runout.pipeline import plan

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
    estimated_wall_time_s: float
    soft_time_limit_s: float
    hard_time_limit_s: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LimitExceeded:
    """One limit a request breaks, named by the field that decides it."""

    field: str
    message: str
    value: float
    limit: float


def dt_field(request) -> str:
    return "run.dt_s" if request.run.dt_s is not None else "run.dt_fraction_of_tc"


def estimate(request, settings: Settings) -> CostEstimate:
    """Particles, steps and time limits of a validated SimulationRequest.

    Raises engine.timestep.TimeStepTooLarge for a dt above the stable limit."""
    p = plan(request)
    steps = p.collapse_steps + p.settling_steps_max
    wall_s = p.particle_steps_max / settings.assumed_particle_steps_per_s
    soft_s = min(settings.max_time_limit_s, max(settings.min_time_limit_s, settings.time_limit_factor * wall_s))
    t_c = p.timing.collision_time_s
    return CostEstimate(
        particles=p.particle_count, collision_time_s=t_c if t_c != float("inf") else None, dt_s=p.dt_s,
        simulated_time_s=request.run.settling.max_time_s + request.run.end_time_s, steps=steps, runs=p.runs,
        particle_steps=p.particle_steps_max, estimated_wall_time_s=wall_s, soft_time_limit_s=soft_s,
        hard_time_limit_s=soft_s + settings.hard_time_limit_grace_s,
    )


def exceeded_limits(request, cost: CostEstimate, settings: Settings) -> list[LimitExceeded]:
    """Every configured limit the request breaks (empty: it may be queued)."""
    count_field = "count" if request.scene.particles.count is not None else "total_mass_kg"
    checks = [
        (f"scene.particles.{count_field}", "particles", cost.particles, settings.max_particles),
        ("run.end_time_s", "simulated time after release (s)", request.run.end_time_s, settings.max_end_time_s),
        (dt_field(request), "time steps per run (worst-case settling + collapse)", cost.steps, settings.max_steps),
        ("scene.particles", "particle-steps (particles x steps x runs)", cost.particle_steps,
         settings.max_particle_steps),
    ]
    return [
        LimitExceeded(field, f"{what}: estimated {value:.4g}, allowed at most {limit:.4g}", value, limit)
        for field, what, value, limit in checks if value > limit
    ]


__all__ = ["CostEstimate", "LimitExceeded", "TimeStepTooLarge", "dt_field", "estimate", "exceeded_limits"]
