"""Cross-field errors that keep the failing field's path (pydantic `loc`).

A plain ValueError raised in a model validator is reported at the model's location, which
is too coarse for a problem+json body. A `ValidationError` raised inside a validator is
merged by pydantic-core into the outer error with the model's location prepended, so
collecting `Problem`s and raising them together gives each one its exact field path, e.g.
`("scene", "particles", "count")`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from pydantic import ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError


@dataclass(frozen=True)
class Problem:
    """One refused value: where (relative to the validating model), what kind, and why."""

    loc: tuple[str | int, ...]
    kind: str  # the error `type`, e.g. "psd_table", "column_fit", "mutually_exclusive"
    message: str
    input: Any = None
    context: dict[str, Any] = field(default_factory=dict)


def raise_problems(title: str, problems: list[Problem]) -> None:
    """Raise all `problems` as one ValidationError; do nothing when there are none."""
    if not problems:
        return
    details = [
        InitErrorDetails(
            # The message is pre-formatted; ctx only adds machine-readable details.
            type=PydanticCustomError(p.kind, p.message, p.context or None),
            loc=p.loc,
            input=p.input,
        )
        for p in problems
    ]
    raise ValidationError.from_exception_data(title, details)


def without_union_tag(error: ValidationError, tags: set[str]) -> ValidationError:
    """The same errors with a leading discriminated-union tag removed from each `loc`, so
    that paths follow the JSON (`psd.radius_m`, not pydantic's `psd.table.radius_m`)."""
    details = [
        InitErrorDetails(
            type=PydanticCustomError(e["type"], e["msg"], e.get("ctx")),
            loc=e["loc"][1:] if e["loc"] and e["loc"][0] in tags else e["loc"],
            input=e["input"],
        )
        for e in error.errors(include_url=False)
    ]
    return ValidationError.from_exception_data(error.title, details)


def json_paths_of(tags) -> Callable:
    """A wrap validator for a field holding a discriminated union with these tags: its errors
    at the JSON's own paths (without_union_tag: `psd.radius_m`, not `psd.table.radius_m`)."""
    tag_set = set(tags)

    def json_paths(cls, value: Any, handler) -> Any:
        try:
            return handler(value)
        except ValidationError as error:
            raise without_union_tag(error, tag_set) from None

    return json_paths
