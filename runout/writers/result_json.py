"""result.json: the run summary, the public contract read by clients and the service."""

from __future__ import annotations

import os
from pathlib import Path

from runout.writers.atomic import atomic_write_bytes
from runout.writers.jsonable import dumps_json


def write_result_json(path: str | os.PathLike, summary: dict) -> Path:
    """Atomically write `summary` as indented strict JSON (key order kept, NaN -> null)."""
    text = dumps_json(summary, indent=2) + "\n"
    return atomic_write_bytes(path, text.encode("utf-8"))
