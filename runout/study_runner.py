"""A study's files and its local driver: the CLI's `runout study`, the worker's study.h5.

runout.study is pure (the ladder, the table, the estimates); this module runs the level
requests in this process (runout.pipeline) and writes study.h5, work_precision.png and
study.json, the one way a study's files are written, by the CLI and the worker alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from api_schemas.study import StudyRequest
from runout.study import (QUANTITY_UNITS, STUDY_H5, STUDY_JSON, WORK_PRECISION_PNG, assemble_study,
                          level_requests, unit_of)
from runout.writers.atomic import atomic_path
from runout.writers.jsonable import dumps_json

__all__ = ["write_study_h5", "write_study_files", "run_study_locally"]


def write_study_h5(path: str | Path, result: dict) -> Path:
    """study.h5: `/levels/<column>` one dataset per table column (NaN for null) with a
    `units` attribute, `/levels/runout_by_seed_m (levels, seeds)`, and the whole study as
    JSON in the root attribute `study`; a scene kind's: its observables as
    `/observables/<name>/{value, error, seed_spread, by_seed (levels, seeds)}`."""
    import h5py

    from runout.writers.h5md import DIMENSIONLESS

    rows = result["levels"]
    units = {"dt_fraction_of_tc": DIMENSIONLESS, "dt_s": "s", "steps": DIMENSIONLESS,
             "particle_steps": DIMENSIONLESS, "wall_time_s": "s", "stopped_at_s": "s"}
    kind = "observables" in rows[0]  # a scene kind's study: its block's observables
    if not kind:
        units.update(QUANTITY_UNITS)
    with atomic_path(path) as temp, h5py.File(temp, "w") as root:
        root.attrs["study"] = dumps_json(result)
        group = root.create_group("levels")
        for column, unit in units.items():
            data = np.array([np.nan if row.get(column) is None else row[column] for row in rows],
                            dtype=np.int64 if column in ("steps", "particle_steps") else np.float64)
            group.create_dataset(column, data=data).attrs["units"] = unit
        seeds = group.create_dataset("seeds", data=np.array(rows[0]["seeds"], dtype=np.int64))
        seeds.attrs["units"] = DIMENSIONLESS
        if not kind:
            by_seed = group.create_dataset("runout_by_seed_m",
                                           data=np.array([row["runout_by_seed_m"] for row in rows]))
            by_seed.attrs["units"] = "m"
            return Path(path)
        for name in rows[0]["observables"]:
            where = root.create_group(f"observables/{name}")
            for column in ("value", "error", "seed_spread"):
                data = [np.nan if row["observables"][name][column] is None else row["observables"][name][column]
                        for row in rows]
                where.create_dataset(column, data=np.array(data, dtype=np.float64)).attrs["units"] = \
                    unit_of(name) or DIMENSIONLESS
            where.create_dataset("by_seed", data=np.array([row["observables"][name]["by_seed"] for row in rows]))
    return Path(path)


class _StudyProgress:
    """Adapts one run's Progress to the whole study, weighting runs by estimated steps."""

    def __init__(self, progress, weights: list[float]):
        self.progress = progress
        self.weights = np.asarray(weights, dtype=float) / max(sum(weights), 1e-300)
        self.index = 0
        self.steps_before = 0
        self.wall_before = 0.0

    def __call__(self, p) -> None:
        from runout.pipeline import Progress

        done = float(self.weights[: self.index].sum() + self.weights[self.index] * p.fraction)
        wall = self.wall_before + p.wall_time_s
        eta = wall * (1.0 - done) / done if done > 0 else None  # cumulative average rate
        self.progress(Progress(min(done, 0.999), p.simulated_time_s, p.end_time_s,
                               self.steps_before + p.steps, wall, eta, p.phase))

    def next_run(self, summary: dict) -> None:
        self.index += 1
        self.steps_before += int(summary["numerics"]["steps"])
        self.wall_before += float(summary["cost"].get("stepping_wall_time_s") or 0.0)


def write_study_files(out_dir: Path, result: dict) -> None:
    """work_precision.png, study.h5, then study.json last (each atomic): the one way a
    study's files are written, by the CLI and by the service's worker alike."""
    from runout.writers.result_json import write_result_json
    from runout.writers.study_plot import write_work_precision_plot

    out_dir = Path(out_dir)
    write_work_precision_plot(out_dir / WORK_PRECISION_PNG, result)
    result["work_precision_plot"] = WORK_PRECISION_PNG
    write_study_h5(out_dir / STUDY_H5, result)
    write_result_json(out_dir / STUDY_JSON, result)


def run_study_locally(study: StudyRequest, out_dir: Path, progress=None) -> dict:
    """Run every level request sequentially, then write study.h5, work_precision.png and
    study.json (last, atomically) into `out_dir`; return the study.json tree."""
    from runout.pipeline import Progress, plan, run_request, warm_up

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = level_requests(study)
    warm_up()  # one-off compilation must not inflate the first level's wall time
    tracker = None
    if progress is not None:
        tracker = _StudyProgress(progress, [plan(r).particle_steps_estimate for _, _, r in jobs])
    runs = []
    for fraction, seed, request in jobs:
        summary = run_request(request, out_dir, progress=tracker, write_files=False)
        runs.append((fraction, seed, summary))
        if tracker is not None:
            tracker.next_run(summary)
    result = assemble_study(study, runs)
    write_study_files(out_dir, result)
    if progress is not None:
        last = jobs[-1][2].run.end_time_s
        progress(Progress(1.0, last, last, tracker.steps_before, tracker.wall_before, 0.0, "collapse"))
    return result
