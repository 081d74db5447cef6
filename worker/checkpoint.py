"""Checkpoints of long jobs: a redelivered job resumes where the last one left off.

Written at output stops of the collapse at most every `interval_s` of wall time,
atomically, as a pickle of the in-progress run's `runout.resume.JobState` (the Simulation
with its contact history, the observers' series, the runs already finished). The file
lives in the service's own artifacts store, written only by its workers; it is not an
interchange format and is deleted when the job ends.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from runout.pickle_files import read_pickle, write_pickle
from runout.resume import FORMAT_VERSION, JobState

log = logging.getLogger(__name__)


class Checkpointer:
    """Loads, writes (at a bounded rate) and removes one job's checkpoint file.

    In the service each attempt of a job has its own `path` (service.artifacts.
    checkpoint_path) and `frames_path`; `earlier` are the checkpoints of the job's earlier
    attempts, the latest first. `load` takes the first readable of its own and those, and a
    stream of frames in it goes on in a copy at `frames_path` (h5frames.reopened_at): the
    earlier attempt's files are only read, never opened for writing, so one that stalled
    past its lease and wakes up cannot lock this attempt out, nor this one change its files."""

    def __init__(self, path: str | Path, interval_s: float, *, frames_path: str | Path | None = None,
                 earlier: list[Path] | tuple = ()):
        self.path = Path(path)
        self.interval_s = float(interval_s)
        self._frames_path = None if frames_path is None else Path(frames_path)
        self.earlier = [Path(p) for p in earlier]
        self.loaded_from: Path | None = None
        self._last = time.monotonic()
        self.saved = 0

    def load(self) -> JobState | None:
        for source in [self.path, *self.earlier]:
            state = self._read(source)
            if state is not None:
                self.loaded_from = source
                return state
        return None

    def _read(self, source: Path) -> JobState | None:
        from runout.writers.h5frames import reopened_at

        try:
            with reopened_at(self.frames_path):
                state = read_pickle(source)
        except FileNotFoundError:
            return None
        except Exception as exc:  # a torn or foreign file is no state: start over, loudly
            log.warning("ignoring unreadable checkpoint %s: %s", source, exc)
            return None
        if getattr(state, "version", None) != FORMAT_VERSION:
            log.warning("ignoring checkpoint %s of another format", source)
            return None
        return state

    def due(self) -> bool:
        return time.monotonic() - self._last >= self.interval_s

    def save(self, state: JobState) -> None:
        write_pickle(self.path, state)
        self._last = time.monotonic()
        self.saved += 1

    @property
    def frames_path(self) -> Path:
        """Where the job's main run streams its field and particle frames
        (runout.writers.h5frames): beside the checkpoint unless given, so a redelivered
        attempt finds them."""
        if self._frames_path is not None:
            return self._frames_path
        return self.path.with_name(self.path.name + ".frames.h5")

    def clear(self) -> None:
        self.path.unlink(missing_ok=True)
        self.frames_path.unlink(missing_ok=True)
