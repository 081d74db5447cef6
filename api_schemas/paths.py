"""Dotted paths of a request's numeric fields (`scene.contact.rolling.friction`), for the
specs that vary them (sweeps; calibrations can share it).

A path is resolved against the validated model, not only against its JSON: the field must
be declared there, be a number (int or float, not bool), and every block on the way must be
present (`scene.contact.rolling` null means rolling is off: there is no friction to vary).
The scene is the kind's own model (api_schemas.scene_kinds), so a path names that kind's
fields: `scene.cylinder.radius_m` of a cylinder_lift, `scene.channel.width_m` of a column.
`field_range` reads the field's own bounds from its declaration (api_schemas.limits), and
`with_values` writes values into the request's JSON, which is then validated whole, so the
cross-field checks (a column that no longer fits, an output interval above the end time)
apply to every value as well.
"""

from __future__ import annotations

import copy
import types
import typing
from dataclasses import dataclass
from typing import Any

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from .limits import Range


@dataclass(frozen=True)
class NumericField:
    """A resolved path: the field's declaration, whether it holds integers, its bounds."""

    path: str
    info: FieldInfo
    integer: bool
    allowed: Range | None

    def value_problem(self, value: float) -> str | None:
        """Why `value` is not one this field accepts (its own range, an integer), or None."""
        if self.integer and float(value) != int(value):
            return f"{self.path} holds integers; {value:g} is not one"
        if self.allowed is not None and not self.allowed.contains(float(value)):
            return f"{self.path} = {value:g} is outside its allowed range {self.allowed.text()}"
        return None


class PathError(ValueError):
    """A path that names no numeric field of the request; `kind` is the problem type."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def _plain(annotation: Any) -> list[Any]:
    """The types an annotation allows, Optional and Annotated unwrapped."""
    if typing.get_origin(annotation) is typing.Annotated:
        return _plain(typing.get_args(annotation)[0])
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return [t for arg in typing.get_args(annotation) for t in _plain(arg) if t is not type(None)]
    return [annotation]


def field_range(info: FieldInfo) -> Range | None:
    """The interval of a field's bounds (ge/gt, le/lt), or None if unbounded."""
    low = high = None
    exclusive = high_exclusive = False
    for item in info.metadata:
        if isinstance(item, annotated_types.Ge):
            low = float(item.ge)
        elif isinstance(item, annotated_types.Gt):
            low, exclusive = float(item.gt), True
        elif isinstance(item, annotated_types.Le):
            high = float(item.le)
        elif isinstance(item, annotated_types.Lt):  # e.g. a drum's Froude number, below 1
            high, high_exclusive = float(item.lt), True
    if low is None and high is None:
        return None
    return Range(-float("inf") if low is None else low, float("inf") if high is None else high,
                 low_exclusive=exclusive, high_exclusive=high_exclusive)


def resolve_numeric(model: BaseModel, path: str) -> NumericField:
    """The numeric field `path` names in the validated `model`; raises PathError
    (`unknown_path`, `absent_block`, `not_numeric`) naming what is wrong."""
    node: Any = model
    parts = path.split(".")
    for depth, part in enumerate(parts):
        where = ".".join(parts[:depth + 1])
        fields = type(node).model_fields if isinstance(node, BaseModel) else {}
        if part not in fields:
            known = ", ".join(sorted(fields)) or "none (a number, not a block)"
            what = f"{path!r}" if where == path else f"{path!r}: {where!r}"
            raise PathError("unknown_path", f"{what} is not a field of the request (fields there: {known})")
        info = fields[part]
        if depth == len(parts) - 1:
            allowed = _plain(info.annotation)
            if bool in allowed or not allowed or any(t not in (int, float) for t in allowed):
                raise PathError("not_numeric", f"{path!r} is not a numeric field "
                                f"(it holds {getattr(node, part)!r})")
            return NumericField(path, info, integer=allowed == [int], allowed=field_range(info))
        node = getattr(node, part)
        if node is None:
            raise PathError("absent_block", f"{path!r}: {where} is null (off) in the request; "
                            "give that block to vary a field of it")
    raise PathError("unknown_path", f"{path!r} is empty")  # pragma: no cover (split gives >= 1 part)


def with_values(body: dict, values: dict[str, float], integers: frozenset[str] = frozenset()) -> dict:
    """A copy of a request's JSON with each dotted path set (blocks on the way must exist;
    a missing leaf, an optional field left out, is added). Paths in `integers`, and leaves
    that hold an int, get the nearest integer."""
    out = copy.deepcopy(body)
    for path, value in values.items():
        *parents, last = path.split(".")
        node = out
        for part in parents:
            node = node[part]
        integer = path in integers or isinstance(node.get(last), int) and not isinstance(node.get(last), bool)
        node[last] = int(round(value)) if integer else float(value)
    return out
