"""Where a job's result files live: `<artifacts>/<job uuid>/` on a shared filesystem.

Paths are built only from validated job ids and from file names matched against fixed
patterns, so no request text ever reaches the filesystem unchecked.
"""

from __future__ import annotations

import re
import shutil
import uuid
from pathlib import Path

from .store import parse_job_id

RESULT_JSON = "result.json"
RESULT_H5 = "result.h5"
PEAKS_CSV = "peaks.csv"  # runout.writers.csv_tables
RUNOUT_CSV = "runout.csv"
PLOTS_DIR = "plots"
PLOT_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def _checked(job_id: str) -> str:
    canonical = parse_job_id(job_id)
    if canonical is None:
        raise ValueError(f"not a job id: {job_id!r}")
    return canonical


def job_dir(artifacts_dir: Path, job_id: str) -> Path:
    """The published result directory of a job."""
    return Path(artifacts_dir) / _checked(job_id)


def attempt_dir(artifacts_dir: Path, job_id: str, attempt: int) -> Path:
    """Where attempt `attempt` writes before it is published by one rename."""
    return Path(artifacts_dir) / f"{_checked(job_id)}.tmp-{int(attempt)}"


def plot_path(artifacts_dir: Path, job_id: str, name: str) -> Path | None:
    """plots/<name>.png of a job, or None if the name is not a plot name."""
    if not PLOT_NAME.fullmatch(name):
        return None
    return job_dir(artifacts_dir, job_id) / PLOTS_DIR / f"{name}.png"


def plot_names(artifacts_dir: Path, job_id: str) -> list[str]:
    """Names of the published plots, sorted."""
    folder = job_dir(artifacts_dir, job_id) / PLOTS_DIR
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.png") if PLOT_NAME.fullmatch(p.stem))


def checkpoint_path(artifacts_dir: Path, job_id: str) -> Path:
    """Where a running job keeps its checkpoint (beside, not inside, its result directory)."""
    return Path(artifacts_dir) / f"{_checked(job_id)}.checkpoint"


def frames_path(artifacts_dir: Path, job_id: str) -> Path:
    """Where an ensemble simulation's main run streams its frames until the simulation is
    gathered (runout.writers.h5frames; beside the result directory, like checkpoints)."""
    return Path(artifacts_dir) / f"{_checked(job_id)}.frames.h5"


def outcome_path(artifacts_dir: Path, job_id: str) -> Path:
    """Where one run of an ensemble leaves its engine outcome for the gathering."""
    return Path(artifacts_dir) / f"{_checked(job_id)}.outcome"


def remove_attempts(artifacts_dir: Path, job_id: str) -> None:
    """Delete leftovers of earlier attempts (a worker that died mid-write)."""
    for stale in Path(artifacts_dir).glob(f"{_checked(job_id)}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)


def publish(artifacts_dir: Path, job_id: str, attempt: int) -> Path:
    """Move an attempt's directory into place; an unpublished leftover is replaced."""
    source = attempt_dir(artifacts_dir, job_id, attempt)
    target = job_dir(artifacts_dir, job_id)
    if target.exists():
        stale = Path(artifacts_dir) / f"{_checked(job_id)}.stale-{int(attempt)}"
        target.rename(stale)
        shutil.rmtree(stale, ignore_errors=True)
    source.rename(target)
    return target


def _gone_is_fine(function, path, exc_info) -> None:
    """rmtree error handler: a file another deleter removed first is no error; others are."""
    if not issubclass(exc_info[0], FileNotFoundError):
        raise exc_info[1]


def remove_job_files(artifacts_dir: Path, job_id: str) -> None:
    """Delete everything of a job in the artifacts directory: its result directory, attempt
    and stale directories, its checkpoint and the frames file beside it (all named
    `<id>` or `<id>.*`). The result directory is first renamed aside, so a removal that is
    cut short leaves no half result under the published name and the next one finishes it.
    Errors other than a file already gone are raised (the caller keeps the record then)."""
    root = Path(artifacts_dir)
    canonical = _checked(job_id)
    try:
        (root / canonical).rename(root / f"{canonical}.deleting-{uuid.uuid4().hex[:12]}")
    except FileNotFoundError:
        pass
    for path in root.glob(f"{canonical}.*"):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, onerror=_gone_is_fine)
        else:
            path.unlink(missing_ok=True)
