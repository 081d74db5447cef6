"""The resumable state of a request's runs: what a checkpoint holds and how a run asks for one.

The pipeline (runout.pipeline, runout.ensemble) builds a `JobState` at the output stops of
the collapse, where the state is complete, and hands it to whatever `Checkpoint` the
caller gave it; resuming from one gives bitwise the same result as an uninterrupted run,
because stepping does not depend on how the steps are chunked. Where and how often it is
written is the worker's business (worker/checkpoint.py): the core only defines the state.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

FORMAT_VERSION = 2  # 2: streamed frames (FrameStream) and the collapse's rest window

@dataclass
class InProgress:
    """The engine run that was collapsing when the checkpoint was taken."""

    column: object  # engine.column.PreparedColumn (its Simulation)
    observers: object  # runout.observers.Observers (shares that Simulation)
    steps_since_release: int
    released_j: float  # kinetic + potential + elastic at the release
    settling_steps: int


@dataclass
class JobState:
    """Everything needed to go on: which run of the request, and what came before it."""

    run_index: int
    outcomes: dict
    steps_before: int
    stepping_wall_before_s: float
    in_progress: InProgress | None
    written_at: float = field(default_factory=time.time)
    version: int = FORMAT_VERSION


class Checkpoint(Protocol):
    """What a run needs from a checkpoint store: the last state, whether one is due, write one."""

    @property
    def frames_path(self) -> Path:
        """Where the main run streams its frames, so that a resumed attempt finds them."""

    def load(self) -> JobState | None: ...

    def due(self) -> bool: ...

    def save(self, state: JobState) -> None: ...

    def clear(self) -> None: ...
