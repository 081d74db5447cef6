"""Settled columns computed before, reused: a content-addressed cache of released packings.

Settling is a third of the steps of the seed's case and most of a tall column's. A
settled column depends only on the scene, the seed, the settling protocol, the time step
and the engine's code, so it is stored under the SHA-256 of exactly those (the engine
by the hash of its source files, the numpy/numba versions and the machine code numba
makes on this host: workers of other CPUs sharing the artifacts round differently) as a
pickle of the released `engine.column.PreparedColumn`, the same object a checkpoint
carries. Continuing from an unpickled column is bitwise the same run
(tests/runout/test_settled_cache.py): a cached request gives the same result as a fresh
one, but for the time it took.

Where: `RUNOUT_SETTLED_CACHE_DIR` (the CLI's default `~/.cache/runout/settled`; the
service's workers use `<artifacts>/settled`), at most `RUNOUT_SETTLED_CACHE_BYTES`
(default 1 GiB), least recently used first out; `RUNOUT_SETTLED_CACHE_DIR=off` turns it
off. Files are written atomically; an unreadable entry is removed and recomputed.

Who shares: the service's job driver scopes the cache to the job's tenant (`use_scope`),
so a tenant reuses only the packings its own jobs settled: another tenant's identical
scene and seed is a miss, and neither `column.settling.reused_from_cache` nor the run's
time tells one tenant what another ran (issue 32, item 8). The entries still share one
folder and its LRU budget. Without a scope (the CLI) the addresses are as they were.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from functools import lru_cache
from pathlib import Path

from .pickle_files import read_pickle, write_pickle

log = logging.getLogger(__name__)

DEFAULT_MAX_BYTES = 2**30
OFF = "off"
_ENGINE_DIR = Path(__file__).resolve().parent.parent / "engine"


def codegen_identity() -> str:
    """numba's description of the code it makes here (target triple, CPU model, instruction
    set): kernels compiled for another model, with vector gathers for one, round in other
    places, and the same packing settles to other bits
    (docs/benchmarks.md, "Why the kernel is as it is: Haswell's CPU model on Zen 3")."""
    import engine  # noqa: F401  (its choice of CPU model comes first)
    from numba.core.registry import cpu_target

    return repr(cpu_target.target_context.codegen().magic_tuple())


@lru_cache(maxsize=1)
def engine_fingerprint() -> str:
    """Hash of the engine's source, the numeric libraries and the code they make here: a
    changed engine, or another machine's, never reuses a packing an older one settled."""
    import numba
    import numpy

    digest = hashlib.sha256(f"numpy {numpy.__version__} numba {numba.__version__}".encode())
    digest.update(codegen_identity().encode())
    for path in sorted(_ENGINE_DIR.rglob("*.py")):
        digest.update(path.relative_to(_ENGINE_DIR).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


_scope: str | None = None


def use_scope(name: str | None) -> None:
    """Scope the addresses to `name` (the service: the job's tenant) until changed; None: the
    unscoped addresses of the CLI."""
    global _scope
    _scope = name


def key(request, the_plan, seed: int) -> str:
    """The content address of a settled column: everything settling depends on (the
    engine's code included; not the kernel or the threads, whose packings are the same bits),
    and the scope (`use_scope`) when one is set."""
    scene = request.scene.model_dump(mode="json")
    scene["material"].pop("card", None)  # a material card's record is informational (service.materials)
    inputs = {"scene": scene, "settling": request.run.settling.model_dump(mode="json"),
              "seed": int(seed), "dt_s": float(the_plan.dt_s).hex(), "count": int(the_plan.particle_count),
              "engine": engine_fingerprint()}
    if _scope is not None:
        inputs["scope"] = _scope
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


_default_dir: Path | None = None


def use_default(folder: Path) -> None:
    """Where the cache lives when RUNOUT_SETTLED_CACHE_DIR is unset (the service's workers:
    `<artifacts>/settled`, shared by every worker that shares the artifacts)."""
    global _default_dir
    _default_dir = Path(folder)


def directory() -> Path | None:
    """Where the cache lives now (None: off)."""
    value = os.environ.get("RUNOUT_SETTLED_CACHE_DIR")
    if value is None:
        return _default_dir or Path.home() / ".cache" / "runout" / "settled"
    return None if value.strip().lower() == OFF or not value.strip() else Path(value)


def max_bytes() -> int:
    try:
        return int(os.environ.get("RUNOUT_SETTLED_CACHE_BYTES", DEFAULT_MAX_BYTES))
    except ValueError:
        return DEFAULT_MAX_BYTES


def load(address: str):
    """The cached PreparedColumn, or None (a miss, the cache off, or an unreadable entry)."""
    folder = directory()
    if folder is None:
        return None
    path = folder / f"{address}.pickle"
    try:
        column = read_pickle(path)
        os.utime(path)  # recently used
        return column
    except FileNotFoundError:
        return None
    except Exception as exc:  # torn or foreign: drop it, settle afresh
        log.warning("dropping unreadable settled column %s: %s", path, exc)
        path.unlink(missing_ok=True)
        return None


def store(address: str, column) -> None:
    """Keep a freshly released column; evict the least recently used beyond the cap."""
    folder = directory()
    if folder is None:
        return
    try:
        write_pickle(folder / f"{address}.pickle", column)
        _evict(folder, max_bytes())
    except OSError as exc:  # a full or read-only disk costs the reuse, not the run
        log.warning("could not cache a settled column in %s: %s", folder, exc)


def _evict(folder: Path, limit: int) -> None:
    entries = []
    for path in folder.glob("*.pickle"):
        try:
            stat = path.stat()
        except FileNotFoundError:
            continue
        entries.append((stat.st_mtime, stat.st_size, path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries):
        if total <= limit:
            break
        path.unlink(missing_ok=True)
        total -= size
