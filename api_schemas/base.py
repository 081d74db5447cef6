"""The one model configuration every request model shares."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class RequestModel(BaseModel):
    """Unknown fields are refused (a typo must not silently fall back to a default);
    instances are frozen so that shared presets cannot be changed by their users."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class ResultModel(BaseModel):
    """Result blocks are strict too: every key the pipeline writes is declared here."""

    model_config = ConfigDict(extra="forbid")
