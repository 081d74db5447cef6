"""api_schemas: the public request/result contract (pydantic v2), shared by the service,
the worker, the CLI and the client. Ranges and defaults live in `api_schemas.limits`."""

from .presets import PRESET_DESCRIPTIONS, PRESETS, get_preset, preset_names
from .request import DEFAULT_OUTPUTS, Output, SimulationRequest
from .result import RunResult
from .study import StudyRequest, StudyResult

__all__ = [
    "DEFAULT_OUTPUTS", "Output", "PRESETS", "PRESET_DESCRIPTIONS", "RunResult",
    "SimulationRequest", "StudyRequest", "StudyResult", "get_preset", "preset_names",
]
