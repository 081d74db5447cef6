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
PARAVIEW_DIR = "paraview"  # runout.writers.vtk: .vtp/.vti frames and their .pvd indexes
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


def paraview_files(artifacts_dir: Path, job_id: str) -> list[Path]:
    """The published ParaView files of a job (frames, the channel, .pvd indexes), sorted;
    none when the job wrote none."""
    folder = job_dir(artifacts_dir, job_id) / PARAVIEW_DIR
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix in (".vtp", ".vti", ".pvd", ".vtu"))


def plot_names(artifacts_dir: Path, job_id: str) -> list[str]:
    """Names of the published plots, sorted."""
    folder = job_dir(artifacts_dir, job_id) / PLOTS_DIR
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.png") if PLOT_NAME.fullmatch(p.stem))


def _of_attempt(artifacts_dir: Path, job_id: str, what: str, attempt: int | None, suffix: str = "") -> Path:
    tail = "" if attempt is None else f"-{int(attempt)}"
    return Path(artifacts_dir) / f"{_checked(job_id)}.{what}{tail}{suffix}"


def checkpoint_path(artifacts_dir: Path, job_id: str, attempt: int | None = None) -> Path:
    """Where attempt `attempt` of a running job keeps its checkpoint (beside, not inside, its
    result directory), `<id>.checkpoint-<attempt>`; its streamed frames lie beside it
    (worker.checkpoint). Every attempt writes only its own, so an attempt that stalled past
    its lease never shares a file with the one that took over: that one copies what it
    resumes from into its own paths. Without `attempt`: the name of the one checkpoint a job
    had before (`<id>.checkpoint`), still resumed from."""
    return _of_attempt(artifacts_dir, job_id, "checkpoint", attempt)


_CHECKPOINT = re.compile(r"^\.checkpoint(?:-(\d+))?$")


def checkpoints(artifacts_dir: Path, job_id: str, before: int | None = None) -> list[Path]:
    """The checkpoints of a job's attempts (before attempt `before`, if given), the latest
    attempt's first; the one of the former single name counts as attempt 0."""
    canonical = _checked(job_id)
    found = []
    for path in Path(artifacts_dir).glob(f"{canonical}.checkpoint*"):
        match = _CHECKPOINT.match(path.name[len(canonical):])
        attempt = int(match.group(1) or 0) if match else None
        if attempt is not None and (before is None or attempt < before):
            found.append((attempt, path))
    return [path for _, path in sorted(found, reverse=True)]


def frames_path(artifacts_dir: Path, job_id: str, attempt: int | None = None) -> Path:
    """Where attempt `attempt` of an ensemble simulation's main run streams its frames until
    the simulation is gathered (runout.writers.h5frames; beside the result directory, like
    checkpoints): `<id>.frames-<attempt>.h5`, `job_id` the ensemble simulation's and
    `attempt` its main run's. Without `attempt`: the former single name."""
    return _of_attempt(artifacts_dir, job_id, "frames", attempt, ".h5")


def outcome_path(artifacts_dir: Path, job_id: str, attempt: int | None = None) -> Path:
    """Where attempt `attempt` of one run of an ensemble leaves its engine outcome for the
    gathering, which reads the one of the attempt that published the run. Without
    `attempt`: the former single name."""
    return _of_attempt(artifacts_dir, job_id, "outcome", attempt)


def remove_attempt(artifacts_dir: Path, job_id: str, attempt: int) -> None:
    """Delete attempt `attempt`'s unpublished directory (an attempt removes its own only:
    another attempt's may belong to the worker that holds the job now)."""
    shutil.rmtree(attempt_dir(artifacts_dir, job_id, attempt), ignore_errors=True)


def _remove(paths) -> None:
    for path in paths:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def remove_leftovers(artifacts_dir: Path, job_id: str) -> None:
    """Once a job has ended: every attempt's unpublished directory and checkpoint with its
    frames (those of attempts that lost their lease included; no attempt needs them any
    more). Not the result, nor what an ensemble's gathering still reads."""
    canonical = _checked(job_id)
    root = Path(artifacts_dir)
    _remove([*root.glob(f"{canonical}.tmp-*"), *root.glob(f"{canonical}.checkpoint*"),
             *root.glob(f"{canonical}.stale-*")])


def remove_frames(artifacts_dir: Path, job_id: str) -> None:
    """An ensemble simulation's streamed frames, of every attempt of its main run."""
    _remove(Path(artifacts_dir).glob(f"{_checked(job_id)}.frames*.h5"))


def remove_outcomes(artifacts_dir: Path, job_id: str) -> None:
    """A run's outcomes, of every attempt (the gathering has read the one it needed)."""
    _remove(Path(artifacts_dir).glob(f"{_checked(job_id)}.outcome*"))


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
