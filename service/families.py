"""An ensemble simulation as a family of jobs: one child job a run, spread over the workers.

A request with several runs (`run.seeds`, `run.companion_run`) is stored as the simulation
the client sees plus one child simulation job per planned run (`runout.pipeline.
planned_runs`), whose request is only `{"run_index": i}`: the parent holds the request.
Workers claim the children like any job (the parent waits: a job with children is never
claimed by `claim_next`), each runs `runout.ensemble.run_one` and leaves its Outcome beside
its checkpoint; the last child to end has the parent gathered (`worker.jobdriver`), into
exactly the result a sequential run gives. Cancellation, crash recovery, tenant limits
and deletion work on the family as they do for a study's levels.
"""

from __future__ import annotations

from api_schemas import SimulationRequest
from runout.pipeline import planned_runs
from runout.plan import request_of_run

from .cost import run_cost_weights

RUN_INDEX = "run_index"


def run_children(request: SimulationRequest, estimate: dict) -> list[tuple[dict, dict]] | None:
    """(request, cost) of each run of an ensemble; None for a single run (no family).

    A child's cost carries the parent's time limits and no stored bytes (the parent's
    estimate counts them once), and mpi_ranks only where its own run is LAMMPS' (a
    cross-check's), which routes it to the MPI workers (worker.celery_app.queue_of)."""
    runs = planned_runs(request)
    if len(runs) < 2 or not request.is_column:  # a scene kind runs its seeds in its own job
        return None
    share = 1.0 / len(runs)
    weights = run_cost_weights(request)  # a LAMMPS run costs more per particle-step than ours
    children = []
    for i, (kind, seed, the_plan) in enumerate(runs):
        time_share = share if len(set(weights)) == 1 else weights[i] / sum(weights)
        cost = {**estimate, "runs": 1, "output_bytes": 0,
                "particle_steps": estimate["particle_steps"] * share,
                "estimated_wall_time_s": estimate["estimated_wall_time_s"] * time_share,
                "mpi_ranks": estimate.get("mpi_ranks", 0) if request_of_run(request, kind).run.engine == "lammps" else 0,
                "run": {"index": i, "kind": kind, "seed": seed, "dt_s": the_plan.dt_s}}
        children.append(({RUN_INDEX: i}, cost))
    return children


def is_run(request: dict) -> bool:
    """A child job that is one run of an ensemble simulation."""
    return isinstance(request, dict) and set(request) == {RUN_INDEX}


def run_label(cost: dict | None) -> str:
    run = (cost or {}).get("run") or {}
    kind, seed = run.get("kind", "run"), run.get("seed")
    return {"main": f"the main run (seed {seed})", "companion": f"the companion run at 2 dt (seed {seed})",
            "cross_check": f"the cross-check on the other engine (seed {seed})",
            "protocol_matched": f"the cross-check's run with springs from zero (seed {seed})"}.get(
        kind, f"ensemble seed {seed}")
