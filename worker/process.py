"""What every worker process does once: name itself and warm up the numba kernels."""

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
