"""Large states (checkpoints, settled columns, run outcomes) pickled to and from files.

Streamed through the file rather than built as one bytes object first: `pickle.dumps` and
`pickle.loads(path.read_bytes())` hold a second copy of the whole state, gigabytes for a
1e6-particle scene (docs/benchmarks.md, "Memory"). With protocol 5 numpy arrays are read
straight into the buffers they then use.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from runout.writers.atomic import atomic_write


def write_pickle(path: str | os.PathLike, obj) -> Path:
    """Pickle `obj` to `path` atomically (a reader sees the old file, the new one, or none)."""
    def dump(temp: Path) -> None:
        with open(temp, "wb") as f:
            pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)

    return atomic_write(path, dump)


def read_pickle(path: str | os.PathLike):
    """The object pickled at `path` (FileNotFoundError if there is none)."""
    with open(path, "rb") as f:
        return pickle.load(f)
