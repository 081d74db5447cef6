"""RFC 9457 problem details: every error the API returns is `application/problem+json`.

Validation errors keep the failing field's path in the request's own terms
(`scene.particles.psd.radius_m[1]`; the discriminator tag of a union is not part of the
path) and the field's allowed range, so that a client can point at the input to fix.
"""

from __future__ import annotations

import logging
from http import HTTPStatus
import types
import typing
from typing import Any, Union

from annotated_types import Ge, Gt, Le, Lt
from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from api_schemas.misplaced import misplaced_hint
from pydantic.fields import FieldInfo
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

log = logging.getLogger(__name__)

MEDIA_TYPE = "application/problem+json"
TYPE_BASE = "urn:runout:problem:"


class ProblemException(Exception):
    """Raised by endpoints; turned into a problem+json response by the handler below."""

    def __init__(self, status: int, title: str, detail: str, *, kind: str | None = None,
                 headers: dict[str, str] | None = None, **extra: Any):
        super().__init__(detail)
        self.status, self.title, self.detail = status, title, detail
        self.kind, self.headers, self.extra = kind, headers or {}, extra


def key_reused(thing: str, id_field: str, existing_id: str) -> ProblemException:
    """The 422 of an Idempotency-Key used before with another body, naming the first record."""
    return ProblemException(422, "Idempotency-Key reused", f"Idempotency-Key already used for {thing} "
                            f"{existing_id} with another body; use a new key for a different {thing}",
                            kind="idempotency-key-reused", **{id_field: existing_id})


def too_many_held(title: str, things: str, held: int, limit: int, error_type: str, setting: str) -> ProblemException:
    """The 422 `limits-exceeded` of a tenant that holds its limit of stored records."""
    message = f"this tenant holds {held} {things}, allowed at most {limit} ({setting}); delete {things} it no longer needs"
    return ProblemException(422, title, message, kind="limits-exceeded",
                            errors=[{"field": "body", "in": "body", "message": message, "type": error_type,
                                     "value": held, "limit": limit}])


def not_owned(thing: str, record_id: str) -> ProblemException:
    """The 404 of a tenant's stored record (a card, a geometry) that is not theirs, or not there."""
    return ProblemException(404, "Not Found", f"no {thing} {record_id!r} for this API key", kind="not-found")


def owned(get, record_id: str, tenant: str, thing: str):
    """The tenant's record by id through get(canonical id, tenant); not_owned for a malformed id,
    an unknown one and someone else's alike."""
    from .store import parse_job_id

    canonical = parse_job_id(record_id)
    record = get(canonical, tenant) if canonical else None
    if record is None:
        raise not_owned(thing, record_id)
    return record


def problem_response(request: Request, status: int, title: str, detail: str, *, kind: str | None = None,
                     headers: dict[str, str] | None = None, **extra: Any) -> JSONResponse:
    body = {"type": TYPE_BASE + kind if kind else "about:blank", "title": title, "status": status,
            "detail": detail, "instance": request.url.path, **extra}
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE, headers=headers)


# --- field paths and allowed ranges ------------------------------------------------------

def _unwrap(annotation: Any) -> tuple[Any, list]:
    """Strip Annotated[...] layers, collecting their metadata."""
    metadata: list = []
    while typing.get_origin(annotation) is typing.Annotated:
        args = typing.get_args(annotation)
        annotation, metadata = args[0], metadata + [m for m in args[1:] if not isinstance(m, FieldInfo)]
        metadata += [m for a in args[1:] if isinstance(a, FieldInfo) for m in a.metadata]
    return annotation, metadata


def _members(annotation: Any) -> list:
    """The members of a union (each stripped of its Annotated layers: a callable
    discriminator's members are Annotated[Model, Tag(...)]), else the annotation alone."""
    if typing.get_origin(annotation) in (Union, types.UnionType):
        return [_unwrap(a)[0] for a in typing.get_args(annotation) if a is not type(None)]
    return [annotation]


def _tagged_member(members: list, tag: Any) -> Any:
    """The member whose `kind` is `tag`: its default, or one of its Literal's values."""
    for member in members:
        kind = getattr(member, "model_fields", {}).get("kind")
        if kind is None:
            continue
        literals = [v for m in _members(_unwrap(kind.annotation)[0]) for v in typing.get_args(m)]
        if kind.default == tag or tag in literals:
            return member
    return None


def _field_of(members: list, name: str, indexed: bool) -> FieldInfo | None:
    """Field `name` of the model members of a union; a list-typed one when an index follows
    (FastAPI drops the discriminator tag from `loc`, so the member is not named)."""
    found = [m.model_fields[name] for m in members
             if isinstance(m, type) and issubclass(m, BaseModel) and name in m.model_fields]
    listed = [f for f in found if typing.get_origin(_unwrap(f.annotation)[0]) in (list, tuple)]
    return (listed if indexed and listed else found or [None])[0]


def resolve_field(model: type[BaseModel] | None, loc: tuple) -> tuple[str, list]:
    """('scene', 'particles', 'psd', 'table', 'radius_m', 1) -> ('scene.particles.psd.radius_m[1]',
    constraints of that value)."""
    path = ""
    current: Any = model
    metadata: list = []
    for i, part in enumerate(loc):
        members = [m for m in _members(current) if m is not None]
        if isinstance(part, int):
            path += f"[{part}]"
            items = [typing.get_args(m)[0] for m in members if typing.get_origin(m) in (list, tuple)
                     and typing.get_args(m)]
            current, metadata = _unwrap(items[0]) if items else (None, [])
            continue
        tagged = _tagged_member(members, part) if len(members) > 1 else None
        if tagged is not None:
            current = tagged
            continue
        path += f".{part}" if path else str(part)
        info = _field_of(members, part, indexed=i + 1 < len(loc) and isinstance(loc[i + 1], int))
        if info is None:
            current, metadata = None, []
            continue
        current, metadata = _unwrap(info.annotation)
        metadata = list(info.metadata) + metadata
    return path, metadata


def allowed_range(metadata: list) -> str | None:
    """'[1e-05, 0.5]', '(0, 100]' ... from annotated-types bounds, or None without bounds."""
    low = next((("[", m.ge) for m in metadata if isinstance(m, Ge)), None) or \
        next((("(", m.gt) for m in metadata if isinstance(m, Gt)), None)
    high = next(((m.le, "]") for m in metadata if isinstance(m, Le)), None) or \
        next(((m.lt, ")") for m in metadata if isinstance(m, Lt)), None)
    if low is None and high is None:
        return None
    left = f"{low[0]}{low[1]:g}" if low else "(-inf"
    right = f"{high[0]:g}{high[1]}" if high else "inf)"
    return f"{left}, {right}"


MAX_REPORTED_ERRORS = 20
"""Errors listed in a 422; the rest are counted (`errors_total`). A hostile body can carry
10^5 invalid items: listing them all cost seconds of the event loop and 20 MB answers."""


def field_errors(errors: list[dict], body_model: type[BaseModel] | None) -> list[dict]:
    """pydantic / FastAPI errors as problem `errors` entries: field, in, message, type
    (the first MAX_REPORTED_ERRORS of them)."""
    out = []
    for error in errors[:MAX_REPORTED_ERRORS]:
        loc = tuple(error.get("loc", ()))
        where = loc[0] if loc and loc[0] in ("body", "query", "path", "header") else "body"
        rest = loc[1:] if loc and loc[0] == where else loc
        model = body_model if where == "body" else None
        path, metadata = resolve_field(model, rest)
        message = error.get("msg", "invalid value")
        entry = {"field": path or where, "in": where, "message": message, "type": error.get("type")}
        hint = misplaced_hint(path) if error.get("type") == "extra_forbidden" and path else None
        if hint is not None:
            entry["hint"] = hint
            entry["message"] = f"{message}: {hint}"
        allowed = allowed_range(metadata)
        if allowed is not None:
            entry["allowed"] = allowed
            if allowed not in message:
                entry["message"] = f"{message} (allowed range {allowed})"
        out.append(entry)
    return out


def validation_problem(errors: list[dict], total: int | None = None) -> ProblemException:
    """The 422 `validation-error` problem for `errors` entries (field, in, message, type):
    at most MAX_REPORTED_ERRORS listed, `errors_total` counting all (`total`, when the caller
    formatted only the first ones)."""
    total = max(total or 0, len(errors))
    listed = errors[:MAX_REPORTED_ERRORS]
    first = listed[0] if listed else {"field": "body", "message": "invalid request"}
    detail = f"{total} invalid field(s); first: {first['field']}: {first['message']}"
    if total > len(listed):
        detail += f" ({len(listed)} listed in errors, {total - len(listed)} more not shown)"
    return ProblemException(422, "Request validation failed", detail, kind="validation-error", errors=listed,
                            errors_total=total)


# --- handlers ------------------------------------------------------------------------

def allowed_methods(app, path: str) -> list[str]:
    """Every method some route serves at `path` (Starlette's 405 names only the first
    route that matched the path, e.g. POST of /v1/simulations without its GET)."""
    allowed = []
    for method in ("DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT"):
        scope = {"type": "http", "path": path, "method": method, "root_path": "", "path_params": {}, "app": app}
        if any(route.matches(scope)[0] == Match.FULL for route in app.router.routes):
            allowed.append(method)
    return allowed


def install_handlers(app, body_model: type[BaseModel] | None) -> None:
    """problem+json for endpoint problems, validation, HTTP errors and anything unexpected."""

    @app.exception_handler(ProblemException)
    async def _problem(request: Request, exc: ProblemException):
        return problem_response(request, exc.status, exc.title, exc.detail, kind=exc.kind,
                                headers=exc.headers, **exc.extra)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        return await _problem(request, validation_problem(field_errors(list(errors), body_model), len(errors)))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        title = HTTPStatus(exc.status_code).phrase
        if exc.status_code == 405:
            allowed = allowed_methods(app, request.url.path)
            return problem_response(
                request, 405, title, f"{request.method} is not a method of {request.url.path}; it allows "
                f"{', '.join(allowed)}", kind="method-not-allowed", headers={"Allow": ", ".join(allowed)},
                allowed=allowed)
        return problem_response(request, exc.status_code, title, str(exc.detail), headers=exc.headers)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(request, 500, "Internal Server Error",
                                "the server failed to answer this request; the error was logged",
                                kind="internal")
