"""Strict HTTP input: what a /v1 route accepts before pydantic sees the request.

- A request body must come with `Content-Type: application/json` (415 otherwise) and be
  UTF-8 JSON (RFC 8259) nested at most MAX_JSON_DEPTH levels deep, with integers of at
  most MAX_INTEGER_DIGITS digits. Anything else is a 400 `malformed-body` problem whose
  `reason` (and `errors[0].type`) says which rule it broke. NaN and ±Infinity tokens
  are parsed and left to the request models, which refuse them naming the field (422:
  the number must be finite).
- Query parameters a route does not define are refused (422), not silently ignored.

`StrictRoute` is the route class of the /v1 routers; it runs both checks before FastAPI
reads the body (FastAPI would answer 422 "Input should be a valid dictionary" for
another media type and a bare 400 for what `json.loads` cannot parse).
"""

from __future__ import annotations

import json
from typing import Any, Callable, Coroutine

from fastapi import Request, Response
from fastapi.routing import APIRoute

from .problems import ProblemException, validation_problem

JSON_MEDIA_TYPE = "application/json"
MAX_JSON_DEPTH = 32
"""Arrays and objects inside each other; a request body needs about 6."""
MAX_INTEGER_DIGITS = 300
"""Longer integer literals are refused while parsing; every accepted one is a finite float."""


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


def _deeper_than(value: Any, limit: int) -> bool:
    """Whether arrays and objects nest more than `limit` levels in a parsed JSON value."""
    stack = [(value, 1)] if isinstance(value, (dict, list)) else []
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            return True
        children = node.values() if isinstance(node, dict) else node
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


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
    if _deeper_than(value, MAX_JSON_DEPTH):
        raise malformed_body(*TOO_DEEP)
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


class StrictRoute(APIRoute):
    """A route that refuses unknown query parameters and checks a JSON body (see above)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        known = sorted(_query_names(self.dependant))
        takes_body = self.body_field is not None

        async def strict_handler(request: Request) -> Response:
            refuse_unknown_query(request, known)
            if takes_body:
                request = JsonBodyRequest(request.scope, request.receive)
                if await request.body():  # an empty body is FastAPI's "Field required" (422)
                    require_json_media_type(request)
                    await request.json()  # problems raised here, outside FastAPI's own parsing
            return await handler(request)

        return strict_handler
