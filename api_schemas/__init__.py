"""api_schemas: the public request/result contract (pydantic v2), shared by the service,
the worker, the CLI and the client. Ranges and defaults live in `api_schemas.limits`.

The result and study models are imported on first use (`from api_schemas import
RunResult` works as before): a local run validates its request before it steps, but
needs the result's models only when it writes the result, and building them (pydantic
compiles each model's validator when its class is made) took 30 ms of the command
line's start
(docs/benchmarks.md, "Why the product path is as it is: imports beside the step loop")."""

import lazy_loader

from .presets import PRESET_DESCRIPTIONS, PRESETS, get_preset, preset_names
from .request import DEFAULT_OUTPUTS, Output, SimulationRequest

__getattr__, _lazy_dir, _ = lazy_loader.attach(
    __name__, submod_attrs={"result": ["RunResult"], "study": ["StudyRequest", "StudyResult"]})

__all__ = [
    "DEFAULT_OUTPUTS",
    "PRESETS",
    "PRESET_DESCRIPTIONS",
    "Output",
    "RunResult",
    "SimulationRequest",
    "StudyRequest",
    "StudyResult",
    "get_preset",
    "preset_names",
]


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_lazy_dir()))
