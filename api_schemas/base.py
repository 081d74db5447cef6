"""The one model configuration every request model shares."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator


class RequestModel(BaseModel):
    """Unknown fields are refused (a typo must not silently fall back to a default);
    instances are frozen so that shared presets cannot be changed by their users.

    Values are strict: a number is a JSON number (not a string, not true/false), an
    integer an integer, a boolean a boolean, and every number is finite (NaN and
    ±Infinity are refused, naming the field). An integer is a valid float (JSON has one
    number type). Python callers may pass tuples where JSON has arrays."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _tuples_as_lists(cls, data: Any) -> Any:
        if isinstance(data, dict) and any(isinstance(value, tuple) for value in data.values()):
            return {key: list(value) if isinstance(value, tuple) else value for key, value in data.items()}
        return data


class ResultModel(BaseModel):
    """Result blocks are strict too: every key the pipeline writes is declared here."""

    model_config = ConfigDict(extra="forbid")
