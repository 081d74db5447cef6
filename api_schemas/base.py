"""The one model configuration every request model shares."""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, GetJsonSchemaHandler, model_validator
from pydantic_core import CoreSchema


class RequestModel(BaseModel):
    """Unknown fields are refused (a typo must not silently fall back to a default);
    instances are frozen so that shared presets cannot be changed by their users.

    Values are strict: a number is a JSON number (not a string, not true/false), an
    integer an integer, a boolean a boolean, and every number is finite (NaN and
    ±Infinity are refused, naming the field). An integer is a valid float (JSON has one
    number type). Python callers may pass tuples where JSON has arrays."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    #: The rules across fields this model checks after each field's own range. A JSON
    #: Schema cannot state them, so the model's schema lists them, its parents' included,
    #: as `x-cross-field-rules` (plain sentences); a broken one is a 422 naming the field.
    cross_field_rules: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: CoreSchema, handler: GetJsonSchemaHandler) -> dict:
        schema = handler(core_schema)
        rules = [rule for klass in reversed(cls.__mro__) for rule in vars(klass).get("cross_field_rules", ())]
        if rules:
            handler.resolve_ref_schema(schema)["x-cross-field-rules"] = rules
        return schema

    @model_validator(mode="before")
    @classmethod
    def _tuples_as_lists(cls, data: Any) -> Any:
        if isinstance(data, dict) and any(isinstance(value, tuple) for value in data.values()):
            return {key: list(value) if isinstance(value, tuple) else value for key, value in data.items()}
        return data


class ResultModel(BaseModel):
    """Result blocks are strict too: every key the pipeline writes is declared here."""

    model_config = ConfigDict(extra="forbid")
