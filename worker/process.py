"""What every worker process does once: name itself and warm up the numba kernels; and
when it must be replaced: after an I/O error of the results' files (`request_recycle`)."""

from __future__ import annotations

import logging
import os
import socket
import uuid

log = logging.getLogger(__name__)


def worker_id() -> str:
    """Unique per process; host and pid let an operator (and the crash test) find it."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


def warm_up() -> None:
    """Compile (or load from cache) the numba kernels before the first job, not inside it."""
    try:
        from runout import pipeline
    except ImportError:
        log.warning("runout.pipeline not importable; no warm-up")
        return
    if hasattr(pipeline, "warm_up"):
        seconds = pipeline.warm_up()
        log.info("kernels ready (%s s)", seconds)


_recycle_reason: str | None = None


def io_error_of(exc: BaseException | None) -> BaseException | None:
    """The I/O error in `exc`'s chain: an OSError (a full disk; h5py raises OSError for most
    file errors), or HDF5's RuntimeError of a failed write ("file write failed ... errno = 28")."""
    seen = 0
    while exc is not None and seen < 16:
        if isinstance(exc, OSError) or _hdf5_write_error(exc):
            return exc
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


def _hdf5_write_error(exc: BaseException) -> bool:
    text = str(exc)
    return isinstance(exc, RuntimeError) and ("file write failed" in text or "errno =" in text)


def request_recycle(reason: str) -> None:
    """Have this process replaced once its job has ended. HDF5 keeps library state per process
    (open identifiers, free lists, its error stack); after a failed write on a full disk the
    next job in the same process died of SIGSEGV, 2 of 2 times (issue 32, item 7), so such a
    process takes no further job."""
    global _recycle_reason
    _recycle_reason = reason
    log.warning("this worker process will be replaced after its job: %s", reason)


def recycle_requested() -> str | None:
    return _recycle_reason
