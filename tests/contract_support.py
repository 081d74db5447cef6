"""The published contract, checked with a JSON Schema validator no one here wrote (jsonschema):
a JSON value against a component of the OpenAPI document, and every declared key present."""

from __future__ import annotations

from jsonschema import Draft202012Validator


def component_validator(openapi: dict, name: str) -> Draft202012Validator:
    """A 2020-12 validator of `#/components/schemas/<name>` (OpenAPI 3.1 schemas are JSON Schema)."""
    schema = {"$ref": f"#/components/schemas/{name}", "components": openapi["components"]}
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema, format_checker=Draft202012Validator.FORMAT_CHECKER)


def validate(openapi: dict, name: str, instance) -> None:
    errors = sorted(component_validator(openapi, name).iter_errors(instance), key=lambda e: list(e.path))
    assert not errors, "\n".join(f"{'.'.join(map(str, e.path)) or '<root>'}: {e.message}" for e in errors[:10])


def missing_keys(openapi: dict, name: str, instance) -> list[str]:
    """Paths of properties the schema declares that `instance` leaves out (null is present)."""
    schemas = openapi["components"]["schemas"]
    missing: list[str] = []

    def resolve(schema: dict) -> dict:
        while "$ref" in schema:
            schema = schemas[schema["$ref"].rsplit("/", 1)[-1]]
        return schema

    def walk(schema: dict, value, path: str) -> None:
        schema = resolve(schema)
        for option in schema.get("anyOf", []):
            option = resolve(option)
            if option.get("type") == "object" and isinstance(value, dict):
                if set(option.get("required", ())) <= set(value):  # the union's option the value is
                    walk(option, value, path)
            elif option.get("type") == "array" and isinstance(value, list):
                walk(option, value, path)
        if isinstance(value, dict) and "properties" in schema:
            for key, sub in schema["properties"].items():
                if key not in value:
                    missing.append(f"{path}.{key}".lstrip("."))
                else:
                    walk(sub, value[key], f"{path}.{key}")
        if isinstance(value, list) and isinstance(schema.get("items"), dict):
            for i, item in enumerate(value):
                walk(schema["items"], item, f"{path}[{i}]")

    walk({"$ref": f"#/components/schemas/{name}"}, instance, "")
    return missing
