"""Free space where results are written: a full disk refuses new work instead of failing it.

A job that meets a full disk fails cleanly (ENOSPC, nothing published), but every job
after it would fail the same way, and HDF5 may be left in a bad state in that process
(issue 32, item 7). So below RUNOUT_MIN_FREE_DISK_BYTES on the artifacts' filesystem,
`/readyz` answers not ready, submissions get 507 with Retry-After, and workers leave queued
jobs queued until space is freed.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .problems import ProblemException


def free_bytes(folder: Path) -> int:
    """Bytes an unprivileged writer may still use on `folder`'s filesystem (its nearest existing
    parent when it does not exist yet)."""
    path = Path(folder)
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free if os.name != "posix" else _statvfs_free(path)


def _statvfs_free(path: Path) -> int:
    stats = os.statvfs(path)
    return stats.f_bavail * stats.f_frsize


def below_floor(folder: Path, floor_bytes: int) -> int | None:
    """The free bytes when they are below `floor_bytes` (> 0), else None."""
    if floor_bytes <= 0:
        return None
    free = free_bytes(folder)
    return free if free < floor_bytes else None


def require_free_disk(folder: Path, floor_bytes: int, retry_after_s: int) -> None:
    """507 `insufficient-storage` problem when the artifacts' filesystem is below the floor."""
    free = below_floor(folder, floor_bytes)
    if free is not None:
        raise ProblemException(
            507, "Insufficient Storage",
            f"the results' filesystem has {free} bytes free, below the service's floor of {floor_bytes} bytes "
            "(RUNOUT_MIN_FREE_DISK_BYTES); no new job is accepted until space is freed: retry later",
            kind="insufficient-storage", headers={"Retry-After": str(retry_after_s)},
            free_bytes=free, min_free_bytes=floor_bytes)
