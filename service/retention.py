"""Removing ended jobs with their files: `DELETE` of an ended job or study, and the
RUNOUT_RETENTION_DAYS pass of the reconciler.

Only ended jobs are removed, and a study only when it and every one of its simulations
have ended: a final state is never left (claims, heartbeats, publication and the
reconciler all act on queued or running rows only), so once a job is seen ended no worker
writes its files any more. Files go first, then the record, in one guarded statement
(JobStore.delete_ended); a removal cut short leaves the record, and the next DELETE or
pass finishes it. Deleted jobs stop counting towards the tenant's storage quota and the
active-jobs limit with their record.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from . import artifacts
from .settings import Settings
from .store import FINAL_STATES, Job, JobStore

log = logging.getLogger(__name__)

DAY_S = 86400.0
SWEEP_LIMIT = 100  # jobs per retention pass (the next pass takes the rest)


def family(store: JobStore, job: Job) -> list[Job]:
    """The job and its children (a study's simulations, an ensemble simulation's runs)."""
    return [job, *store.children(job.id)]


def ended(jobs: list[Job]) -> bool:
    return all(j.state in FINAL_STATES for j in jobs)


def delete_ended(store: JobStore, artifacts_dir: Path, job: Job, tenant: str | None = None) -> tuple[str, ...]:
    """Remove an ended job (a study with its simulations): files, then records. The ids
    removed; () and nothing touched when any of them is still active."""
    jobs = family(store, job)
    if not ended(jobs):
        return ()
    for j in jobs:
        artifacts.remove_job_files(artifacts_dir, j.id)
    return store.delete_ended(job.id, tenant)


def sweep(store: JobStore, settings: Settings, now: float | None = None) -> tuple[str, ...]:
    """One retention pass: top-level jobs that ended more than RUNOUT_RETENTION_DAYS ago
    (by finished_at), every tenant's, with their files. Nothing when retention is off."""
    if settings.retention_days is None:
        return ()
    cutoff = (time.time() if now is None else now) - settings.retention_days * DAY_S
    removed: list[str] = []
    for job in store.ended_before(cutoff, SWEEP_LIMIT):
        try:
            removed.extend(delete_ended(store, settings.resolved_artifacts_dir, job))
        except OSError:  # one unremovable job must not stop the others; its record stays
            log.exception("retention: could not remove the files of job %s; kept", job.id)
    if removed:
        log.info("retention: removed %d job(s) ended over %g day(s) ago: %s", len(removed),
                 settings.retention_days, ", ".join(removed))
    return tuple(removed)
