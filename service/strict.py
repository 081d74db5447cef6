"""Strict HTTP input: what a /v1 route accepts before pydantic sees the request.

- A request body must come with `Content-Type: application/json` (415 otherwise) and be
  UTF-8 JSON (RFC 8259) nested at most MAX_JSON_DEPTH levels deep, with objects of at most
  MAX_OBJECT_MEMBERS members and integers of at most MAX_INTEGER_DIGITS digits. Anything else is a 400 `malformed-body` problem whose
  `reason` (and `errors[0].type`) says which rule it broke. NaN and ±Infinity tokens
  are parsed and left to the request models, which refuse them naming the field (422:
  the number must be finite).
- Query parameters a route does not define are refused (422), not silently ignored.

`StrictRoute` is the route class of the /v1 routers; it runs both checks before FastAPI
reads the body (FastAPI would answer 422 "Input should be a valid dictionary" for
another media type and a bare 400 for what `json.loads` cannot parse).

Hostile bodies (issue 32): the caller is authenticated before the body is parsed (a
request without a valid key costs a header check and one key lookup, whatever its body),
and parsing and the body model's validation run in a worker thread, never on the event
loop, with at most MAX_REPORTED_ERRORS errors formatted. A valid body is validated once
more by FastAPI on the loop; the request models bound every list, so that costs
microseconds to milliseconds.
"""

from __future__ import annotations

import functools
import json
from typing import Any, Callable, Coroutine

from fastapi import Request, Response
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool

from . import disk
from .deps import authenticate, get_tenant
from .geometry_refs import resolve_geometry_refs
from .material_refs import resolve_material_refs
from .problems import MAX_REPORTED_ERRORS, ProblemException, field_errors, validation_problem

JSON_MEDIA_TYPE = "application/json"
MAX_JSON_DEPTH = 32
"""Arrays and objects inside each other; a request body needs about 6."""
MAX_OBJECT_MEMBERS = 256
"""Members of one JSON object; the widest request object (labels) takes 16. Refused before
validation: 7e4 unknown keys cost 0.1 s of pydantic errors, holding the GIL."""
MAX_INTEGER_DIGITS = 300
"""Longer integer literals are refused while parsing; every accepted one is a finite float."""


def resolve_refs(body, store, tenant):
    """A submission's material cards filled in and its stored geometries recorded."""
    return resolve_geometry_refs(resolve_material_refs(body, store, tenant), store, tenant)


def malformed_body(reason: str, message: str) -> ProblemException:
    return ProblemException(400, "Malformed request body", message, kind="malformed-body", reason=reason,
                            errors=[{"field": "body", "in": "body", "type": reason, "message": message}])


class _IntegerTooLong(ValueError):
    pass


def _integer(literal: str) -> int:
    digits = len(literal.lstrip("-"))
    if digits > MAX_INTEGER_DIGITS:
        raise _IntegerTooLong(f"an integer in the body has {digits} digits; at most {MAX_INTEGER_DIGITS} "
                              "are accepted")
    return int(literal)


def _structure_problem(value: Any) -> tuple[str, str] | None:
    """(reason, message) when arrays and objects nest more than MAX_JSON_DEPTH levels, or an
    object has more than MAX_OBJECT_MEMBERS members, in a parsed JSON value; else None."""
    stack = [(value, 1)] if isinstance(value, (dict, list)) else []
    while stack:
        node, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            return TOO_DEEP
        if isinstance(node, dict) and len(node) > MAX_OBJECT_MEMBERS:
            return ("too_many_members", f"an object in the body has {len(node)} members; at most "
                    f"{MAX_OBJECT_MEMBERS} are accepted (no request object has that many fields)")
        children = node.values() if isinstance(node, dict) else node
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return None


TOO_DEEP = ("nesting_too_deep", f"the body nests arrays and objects more than {MAX_JSON_DEPTH} levels deep")


def parse_json_body(raw: bytes) -> Any:
    """The JSON value of a request body; a 400 `malformed-body` problem when it is not one."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise malformed_body("invalid_utf8", f"the body is not UTF-8: {exc.reason} at byte {exc.start}") from None
    try:
        value = json.loads(text, parse_int=_integer)
    except json.JSONDecodeError as exc:
        raise malformed_body("json_syntax", f"the body is not JSON: {exc}") from None
    except _IntegerTooLong as exc:
        raise malformed_body("integer_too_long", str(exc)) from None
    except RecursionError:
        raise malformed_body(*TOO_DEEP) from None
    problem = _structure_problem(value)
    if problem is not None:
        raise malformed_body(*problem)
    return value


def require_json_media_type(request: Request) -> None:
    """415 unless the body is declared `application/json` (parameters such as charset allowed)."""
    declared = request.headers.get("content-type")
    if declared is not None and declared.split(";")[0].strip().lower() == JSON_MEDIA_TYPE:
        return
    got = f"got {declared!r}" if declared is not None else "the header is missing"
    message = f"send the body as JSON with the header 'Content-Type: {JSON_MEDIA_TYPE}' ({got})"
    raise ProblemException(415, "Unsupported Media Type", message, kind="unsupported-media-type",
                           errors=[{"field": "content-type", "in": "header", "type": "media_type",
                                    "message": message}])


def refuse_unknown_query(request: Request, known: list[str]) -> None:
    """422 naming every query parameter the route does not define."""
    unknown = [name for name in request.query_params.keys() if name not in known]
    if unknown:
        takes = f"takes {', '.join(known)}" if known else "takes no query parameters"
        raise validation_problem([{"field": name, "in": "query", "type": "extra_forbidden",
                                   "message": f"unknown query parameter; this endpoint {takes}"}
                                  for name in unknown])


class JsonBodyRequest(Request):
    """A request whose `json()` is `parse_json_body` of its body (FastAPI reads it from here)."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = parse_json_body(await self.body())
        return self._json


def _query_names(dependant) -> set[str]:
    return {field.alias for field in dependant.query_params}.union(*map(_query_names, dependant.dependencies))


def _calls(dependant) -> set:
    return {dependant.call}.union(*map(_calls, dependant.dependencies))


def checked_body(raw: bytes, body_field, model: type[BaseModel] | None,
                 rewrite: Callable[[Any], Any] | None = None) -> Any:
    """The parsed body (after `rewrite`: material cards filled in, service.materials), once
    it validates against the route's body field; else the 400 or 422 problem, with the
    first MAX_REPORTED_ERRORS errors. Runs in a worker thread."""
    value = parse_json_body(raw)
    if rewrite is not None:
        value = rewrite(value)
    try:
        body_field._type_adapter.validate_python(value, from_attributes=True)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        listed = [dict(error, loc=("body", *error.get("loc", ()))) for error in errors[:MAX_REPORTED_ERRORS]]
        raise validation_problem(field_errors(listed, model), len(errors)) from None
    return value


class StrictRoute(APIRoute):
    """A route that refuses unknown query parameters and checks a JSON body (see above)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        known = sorted(_query_names(self.dependant))
        body_field = self.body_field
        annotation = getattr(getattr(body_field, "field_info", None), "annotation", None)
        model = annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None
        needs_tenant = get_tenant in _calls(self.dependant)

        async def strict_handler(request: Request) -> Response:
            refuse_unknown_query(request, known)
            if needs_tenant:  # before the body is looked at: a caller without a key pays nothing for it
                await run_in_threadpool(authenticate, request)
            if body_field is not None:  # a submission: refused while the results' disk is full
                settings = request.app.state.settings
                disk.require_free_disk(settings.resolved_artifacts_dir, settings.min_free_disk_bytes,
                                       settings.retry_after_s)
                request = JsonBodyRequest(request.scope, request.receive)
                raw = await request.body()
                if raw:  # an empty body is FastAPI's "Field required" (422)
                    require_json_media_type(request)
                    rewrite = None
                    if needs_tenant:  # a submission may name material cards: the caller's, filled in
                        tenant, store = authenticate(request), request.app.state.store
                        rewrite = functools.partial(resolve_refs, store=store, tenant=tenant)
                    request._json = await run_in_threadpool(checked_body, raw, body_field, model, rewrite)
            return await handler(request)

        return strict_handler
