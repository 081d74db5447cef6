"""Atomic file writes: a reader sees the old file, the complete new file, or nothing.

Every writer in `runout.writers` goes through `atomic_path`: the content is written to a
fresh temporary file in the target's directory (same file system, so the rename is
atomic), flushed to disk with fsync, and moved over the target with `os.replace`. If the
writer raises (bug, disk full, cancellation), the temporary file is removed and the
exception propagates, so a failed job never leaves a half-written artifact behind.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def _fsync_path(path: Path, *, directory: bool = False) -> None:
    """Flush a file (or, where the platform allows, a directory entry) to disk."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:  # some platforms cannot open directories; the rename still happened
            return
        raise
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _create_temp(target: Path) -> Path:
    """Create an empty, uniquely named hidden file next to `target` (umask applies).

    The temporary name keeps the target's suffix so that tools which infer the format
    from the extension (matplotlib's savefig) still do the right thing.
    """
    while True:
        temp = target.with_name(f".{target.stem}.{secrets.token_hex(6)}.tmp{target.suffix}")
        try:
            fd = os.open(temp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return temp


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces `path` atomically.

    The parent directory is created if needed. On any exception (including
    KeyboardInterrupt) the temporary file is deleted and the exception re-raised.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = _create_temp(target)
    try:
        yield temp
        move_into_place(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def move_into_place(temp: Path, target: Path) -> None:
    """fsync a finished temporary file, rename it over `target`, fsync the directory."""
    _fsync_path(temp)
    os.replace(temp, target)
    _fsync_path(target.parent, directory=True)


def move_flushed_into(directory: Path, names: list[str], source: Path) -> None:
    """Rename files that atomic_write finished (complete and flushed) from `source` into
    `directory` under the same names, then flush `directory` once: each file appears whole."""
    directory.mkdir(parents=True, exist_ok=True)
    for name in names:
        os.replace(source / name, directory / name)
    _fsync_path(directory, directory=True)


def atomic_write(path: str | os.PathLike, writer_fn: Callable[[Path], object]) -> Path:
    """Call `writer_fn(temp_path)` and atomically move the result to `path`; return it."""
    with atomic_path(path) as temp:
        writer_fn(temp)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Atomically write `data` to `path`."""
    return atomic_write(path, lambda temp: temp.write_bytes(data))
