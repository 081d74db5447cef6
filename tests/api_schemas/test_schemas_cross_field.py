"""Rules across fields are described in the published schema (issue 11 §1).

A JSON Schema states each field's type and range; "output interval below end time" it
cannot. Every request model that checks such a rule lists it in `cross_field_rules`,
published as `x-cross-field-rules` in its schema and so in the OpenAPI document
(tests/service/test_service_cross_field_rules.py reads it over HTTP).
"""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import api_schemas
from api_schemas.base import RequestModel

for _module in pkgutil.iter_modules(api_schemas.__path__):
    importlib.import_module(f"api_schemas.{_module.name}")


def _request_models():
    pending, seen = [RequestModel], []
    while pending:
        for sub in pending.pop().__subclasses__():
            if sub not in seen:
                seen.append(sub)
                pending.append(sub)
    return seen


def _own_after_validators(model) -> list[str]:
    return [name for name, deco in model.__pydantic_decorators__.model_validators.items()
            if deco.info.mode == "after" and deco.func.__qualname__.startswith(f"{model.__name__}.")]


MODELS = _request_models()


def test_the_walk_finds_the_models_that_check_across_fields():
    checking = {model.__name__ for model in MODELS if _own_after_validators(model)}
    assert {"RunControl", "Scene", "SimulationRequest", "StudyRequest"} <= checking


@pytest.mark.parametrize("model", [m for m in MODELS if _own_after_validators(m)], ids=lambda m: m.__name__)
def test_every_model_that_checks_across_fields_describes_its_rules(model):
    rules = vars(model).get("cross_field_rules")
    assert rules, f"{model.__name__} checks {_own_after_validators(model)} but declares no cross_field_rules"
    assert all(isinstance(rule, str) and rule.strip() for rule in rules)
    assert model.model_json_schema()["x-cross-field-rules"][-len(rules):] == list(rules)

