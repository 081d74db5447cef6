"""The time numba spends compiling while a job runs, counted where it happens.

A kernel is loaded from numba's cache or compiled at its first call, which lies inside the
first step, the first guard or the first observable, not in the kernel loading that the
pipeline times (runout.pipeline._load_kernels). On a cold cache that was about 35 s that
cost.compile_time_s did not show (issue 31). numba announces every compilation as a
"numba:compile" event (numba.core.event; a cache hit is none); its TimingListener sums
them, nested compilations (a callee inside its caller's) once. numba compiles under one
lock, so the events of other threads (the observer thread's) do not interleave.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class CompileClock:
    """Seconds numba spent compiling while the clock ran (0 where numba's event API is not
    the one known here, 0.60-0.68)."""

    def __init__(self) -> None:
        self._listener = None

    @property
    def seconds(self) -> float:
        listener = self._listener
        return float(listener.duration) if listener is not None and listener.done else 0.0


@contextlib.contextmanager
def counting_compilation() -> Iterator[CompileClock]:
    clock = CompileClock()
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - another numba
        yield clock
        return
    listener = event.TimingListener()
    event.register("numba:compile", listener)
    clock._listener = listener
    try:
        yield clock
    finally:
        event.unregister("numba:compile", listener)
