"""Conversion of result trees (with numpy values) to strict JSON.

result.json and the JSON attributes of result.h5 are read by tools in any language, so
they must be standard JSON: NaN and infinities (e.g. a peak that was never found) become
null, numpy scalars and arrays become plain numbers and lists, and key order is kept.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np


def to_jsonable(value):
    """Return `value` as plain JSON types; non-finite floats become None.

    Raises TypeError for values JSON cannot represent (objects, bytes, ...).
    """
    if value is None or isinstance(value, (str, bool)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, (str, int, np.integer)) or isinstance(key, bool):
                raise TypeError(f"JSON object keys must be str or int, got {key!r}")
            out[str(key)] = to_jsonable(item)
        return out
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    raise TypeError(f"cannot convert {type(value).__name__} to JSON")


def dumps_json(value, *, indent: int | None = None) -> str:
    """Serialise `value` to strict JSON (insertion order kept, NaN -> null)."""
    return json.dumps(to_jsonable(value), indent=indent, allow_nan=False, ensure_ascii=False)
