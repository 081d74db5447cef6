"""Removing ended jobs with their files: `DELETE` of an ended job or study, and the
RUNOUT_RETENTION_DAYS pass of the reconciler.

Only ended jobs are removed, and a study only when it and every one of its simulations
have ended: a final state is never left (claims, heartbeats, publication and the
reconciler all act on queued or running rows only), so once a job is seen ended no worker
writes its files any more. Files go first, then the record, in one guarded statement
(JobStore.delete_ended); a removal cut short leaves the record, and the next DELETE or
pass finishes it. Deleted jobs stop counting towards the tenant's storage quota and the
active-jobs limit with their record. The same pass removes what attempts that lost their
lease left behind once their job has ended (remove_orphans).
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path

from . import artifacts
from .settings import Settings
from .store import FINAL_STATES, Job, JobStore, parse_job_id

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


ORPHAN_SWEEP_INTERVAL_S = 60.0  # between two passes over the artifacts directory for orphans
_next_orphan_sweep = [0.0]  # this process's next (time.monotonic)


def remove_orphans(store: JobStore, artifacts_dir: Path) -> list[str]:
    """Remove what attempts that lost their lease left behind once their job has ended:
    unpublished attempt directories and checkpoints with their frames, a gathered
    ensemble's frames and its runs' outcomes (a stalled attempt that woke up after the job
    ended, or one killed before it removed its own). An active job's files are never
    touched (an attempt may still resume from an earlier one's checkpoint), nor a published
    result; a job whose record is gone loses every file left of it. The names removed."""
    root = Path(artifacts_dir)
    if not root.is_dir():
        return []
    leftovers: dict[str, list[Path]] = {}
    for path in root.iterdir():
        head, dot, tail = path.name.partition(".")
        job_id = parse_job_id(head) if dot else None
        if job_id is not None and not tail.startswith("deleting-"):  # a DELETE's own, finished by it
            leftovers.setdefault(job_id, []).append(path)
    removed: list[str] = []
    for job_id, paths in leftovers.items():
        job = store.get_job(job_id)
        if job is None:
            artifacts.remove_job_files(root, job_id)  # deleted meanwhile: whatever came after it
            removed.extend(p.name for p in paths)
            continue
        if job.state not in FINAL_STATES:
            continue
        parent = store.get_job(job.parent_id) if job.parent_id else None
        gathered = parent is None or parent.state in FINAL_STATES  # an ensemble run's outcome is read until then
        for path in paths:
            tail = path.name.partition(".")[2]
            if tail.startswith("outcome") and not gathered:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
            removed.append(path.name)
    if removed:
        log.info("removed %d file(s) left by attempts of ended jobs: %s", len(removed), ", ".join(sorted(removed)))
    return removed


def sweep(store: JobStore, settings: Settings, now: float | None = None) -> tuple[str, ...]:
    """One retention pass: top-level jobs that ended more than RUNOUT_RETENTION_DAYS ago
    (by finished_at), every tenant's, with their files. Nothing when retention is off.
    Every ORPHAN_SWEEP_INTERVAL_S it also removes the files attempts that lost their lease
    left behind (remove_orphans), whatever the retention."""
    if time.monotonic() >= _next_orphan_sweep[0]:
        _next_orphan_sweep[0] = time.monotonic() + ORPHAN_SWEEP_INTERVAL_S
        try:
            remove_orphans(store, settings.resolved_artifacts_dir)
        except Exception:  # housekeeping: never in the way of the retention or the reconciler
            log.exception("could not remove the files left by attempts of ended jobs")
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
