"""`/v1/geometries` (issue 27, section 2): equipment geometry from STL files, per tenant.

POST takes an STL as a multipart upload (`file`, `name`, `units`), as base64 in JSON, or a
small mesh inline (api_schemas.geometry); the mesh is read by engine.stl, checked, and
stored as a canonical binary STL in metres beside its record (201; Idempotency-Key as for
material cards). GET reads and lists records, GET .../stl answers the stored file, DELETE
removes one (204). Every lookup is by (id, tenant): someone else's geometry, an unknown id
and a malformed one all answer 404. A refused mesh is a 422 naming the field that carried
it (`file`, `stl_base64`, `vertices`, `triangles`) and the limit; nothing is stored then.

The route reads its body itself (StrictRoute checks JSON bodies only), and an STL is larger
than any JSON request: GeometryBodyLimit gives POST /v1/geometries RUNOUT_MAX_GEOMETRY_BYTES
instead of RUNOUT_MAX_BODY_BYTES (413 beyond, before anything is parsed).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, Response
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Receive, Scope, Send

from api_schemas.geometry import (GEOMETRY_EXTENT_M, GEOMETRY_TRIANGLES, GeometryBase64Request, GeometryFields,
                                  GeometryInlineRequest, GeometryList, GeometryResource, GeometryUpload)
from engine import stl

from . import disk
from .deps import SettingsDep, StoreDep, TenantDep
from .limits import BodySizeLimit
from .parents import Cursor, Limit
from .problems import (MAX_REPORTED_ERRORS, MEDIA_TYPE, ProblemException, field_errors, key_reused, not_owned, owned,
                       too_many_held, validation_problem)
from .resources import iso
from .simulations import (CreatedAfter, CreatedBefore, IdempotencyKey, decode_cursor, encode_cursor, page_links,
                          timestamp)
from .store import Geometry, IdempotencyConflict, JobStore, TooManyGeometries, parse_job_id
from .strict import StrictRoute, malformed_body, parse_json_body

GEOMETRIES = "/v1/geometries"
LIMITS = stl.MeshLimits(max_triangles=int(GEOMETRY_TRIANGLES.high), max_extent_m=GEOMETRY_EXTENT_M.high)
STL_MEDIA_TYPE = "model/stl"

router = APIRouter(prefix=GEOMETRIES, tags=["geometries"], route_class=StrictRoute)


class GeometryBodyLimit:
    """BodySizeLimit, with `upload_max_bytes` for POST /v1/geometries."""

    def __init__(self, app: ASGIApp, max_bytes: int, upload_max_bytes: int):
        self.other = BodySizeLimit(app, max_bytes)
        self.upload = BodySizeLimit(app, upload_max_bytes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path")  # with or without the root path, as servers differ
        upload = scope["type"] == "http" and scope.get("method") == "POST" and \
            path in (GEOMETRIES, scope.get("root_path", "") + GEOMETRIES)
        await (self.upload if upload else self.other)(scope, receive, send)


# --- the answers --------------------------------------------------------------------

def geometry_resource(geometry: Geometry) -> dict:
    body, link = geometry.body, f"{GEOMETRIES}/{geometry.id}"
    return {"id": geometry.id, "name": geometry.name, "units": body["units"],
            "triangle_count": body["triangle_count"], "vertex_count": body["vertex_count"],
            "bounding_box_m": body["bounding_box_m"], "area_m2": body["area_m2"], "sha256": body["sha256"],
            "created_at": iso(geometry.created_at), "links": {"self": link, "stl": f"{link}/stl"}}


def _not_found(geometry_id: str) -> ProblemException:
    return not_owned("geometry", geometry_id)


def owned_geometry(store: JobStore, geometry_id: str, tenant: str) -> Geometry:
    return owned(store.get_geometry, geometry_id, tenant, "geometry")


# --- reading the body (a worker thread) --------------------------------------------

def _refused(problems: list[stl.MeshProblem], field_of) -> ProblemException:
    """The 422 of a refused mesh: one error a problem, at the field that carried it, with
    the limit it broke."""
    limit_of = {"too_many_triangles": LIMITS.max_triangles, "too_large": LIMITS.max_extent_m,
                "degenerate": stl.DEGENERATE_AREA_FRACTION}
    errors = []
    for problem in problems:
        entry = {"field": field_of(problem.code), "in": "body", "type": problem.code, "message": problem.message}
        if problem.code in limit_of:
            entry["limit"] = limit_of[problem.code]
        errors.append(entry)
    return validation_problem(errors)


def _validated(model: type[BaseModel], value: Any) -> BaseModel:
    try:
        return model.model_validate(value)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        listed = [dict(error, loc=("body", *error.get("loc", ()))) for error in errors[:MAX_REPORTED_ERRORS]]
        raise validation_problem(field_errors(listed, model), len(errors)) from None


def _from_stl(data: bytes, units: str, field: str) -> stl.TriangleMesh:
    try:
        mesh = stl.read_stl(data, units, max_triangles=LIMITS.max_triangles)
    except stl.StlError as exc:
        raise _refused(exc.problems, lambda code: field) from None
    problems = stl.mesh_problems(mesh, LIMITS)
    if problems:
        raise _refused(problems, lambda code: field)
    return mesh


def _from_upload(form: dict[str, Any], data: bytes | None) -> tuple[GeometryFields, stl.TriangleMesh]:
    fields = _validated(GeometryUpload, form)
    if data is None:
        raise validation_problem([{"field": "file", "in": "body", "type": "missing",
                                   "message": "Field required: the STL file, as the form's `file` part"}])
    return fields, _from_stl(data, fields.units, "file")


def _from_json(raw: bytes) -> tuple[GeometryFields, stl.TriangleMesh]:
    value = parse_json_body(raw)
    inline = isinstance(value, dict) and ("vertices" in value or "triangles" in value)
    if inline and "stl_base64" in value:
        raise validation_problem([{"field": "stl_base64", "in": "body", "type": "mutually_exclusive",
                                   "message": "give stl_base64 (an STL file) or vertices and triangles (an inline "
                                   "mesh), not both"}])
    if not inline:
        body = _validated(GeometryBase64Request, value)
        try:
            data = base64.b64decode(body.stl_base64, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise validation_problem([{"field": "stl_base64", "in": "body", "type": "base64",
                                       "message": f"not base64 (RFC 4648, with padding): {exc}"}]) from None
        return body, _from_stl(data, body.units, "stl_base64")
    body = _validated(GeometryInlineRequest, value)
    mesh = stl.TriangleMesh.from_arrays(body.vertices, body.triangles, body.units)
    problems = stl.mesh_problems(mesh, LIMITS)
    if problems:
        raise _refused(problems, lambda code: "vertices" if code in ("too_large", "non_finite") else "triangles")
    return body, mesh


def _record(fields: GeometryFields, mesh: stl.TriangleMesh) -> tuple[dict, bytes]:
    """The stored record and the canonical STL it describes."""
    data = mesh.to_stl_bytes()
    low, high = mesh.bounding_box_m
    return {"name": fields.name, "units": fields.units, "triangle_count": mesh.triangle_count,
            "vertex_count": mesh.vertex_count, "bounding_box_m": {"min": low.tolist(), "max": high.tolist()},
            "area_m2": mesh.area_m2, "sha256": hashlib.sha256(data).hexdigest()}, data


def _media_type(request: Request) -> str | None:
    declared = request.headers.get("content-type")
    return declared.split(";")[0].strip().lower() if declared is not None else None


async def _read_form(request: Request) -> tuple[dict[str, Any], bytes | None]:
    try:
        async with request.form(max_files=1, max_fields=8) as form:
            fields = {k: v for k, v in form.items() if isinstance(v, str) and k != "file"}
            upload = form.get("file")
            if isinstance(upload, UploadFile):
                return fields, await upload.read()
            return fields, upload.encode("utf-8") if isinstance(upload, str) else None
    except StarletteHTTPException as exc:  # Starlette's answer to a malformed form (python-multipart)
        raise malformed_body("multipart", f"the body is not a multipart form: {exc.detail}") from None


# --- routes -------------------------------------------------------------------------

PROBLEM = {"content": {MEDIA_TYPE: {}}, "description": "problem details (RFC 9457)"}
READ_ERRORS = {status: PROBLEM for status in (401, 404, 422)}
_TEXT = {"type": "string"}
REQUEST_BODY = {"requestBody": {"required": True, "content": {
    "multipart/form-data": {"schema": {
        "type": "object", "required": ["file", "name", "units"], "additionalProperties": False,
        "properties": {"file": {"type": "string", "format": "binary", "description": "The STL file (binary or "
                                "ASCII)."}, **GeometryUpload.model_json_schema()["properties"]}}},
    "application/json": {"schema": {"oneOf": [GeometryBase64Request.model_json_schema(),
                                              GeometryInlineRequest.model_json_schema()]},
                         "example": {"name": "tetrahedron", "units": "mm",  # inline, in the JSON form
                                     "vertices": [[0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 100]],
                                     "triangles": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}}}}}
CREATED = {"description": "created (or, with a repeated Idempotency-Key, replayed): the geometry",
           "headers": {"Location": {"description": "Path of the geometry", "schema": _TEXT},
                       "Idempotent-Replayed": {"description": '"true" when an Idempotency-Key replayed an earlier '
                                               "request", "schema": {"const": "true"}}},
           # OpenAPI links to the geometry created (FastAPI's operation ids of the routes below)
           "links": {name: {"operationId": operation, "parameters": {"geometry_id": "$response.body#/id"}}
                     for name, operation in (("GetGeometry", "get_geometry_v1_geometries__geometry_id__get"),
                                             ("GetGeometryStl", "get_geometry_stl_v1_geometries__geometry_id__stl_get"),
                                             ("DeleteGeometry", "delete_geometry_v1_geometries__geometry_id__delete"))}}


@router.post("", status_code=201, response_model=GeometryResource, openapi_extra=REQUEST_BODY,
             responses={201: CREATED, **{s: PROBLEM for s in (400, 401, 413, 415, 422, 507)}},
             summary="Store a geometry (an STL upload, base64 STL in JSON, or an inline mesh)")
async def create_geometry(request: Request, response: Response, settings: SettingsDep, store: StoreDep,
                          tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    """201 with the record; the same Idempotency-Key with the same mesh answers the same one."""
    disk.require_free_disk(settings.resolved_artifacts_dir, settings.min_free_disk_bytes, settings.retry_after_s)
    media = _media_type(request)
    if media == "multipart/form-data":
        form, data = await _read_form(request)
        fields, mesh = await run_in_threadpool(_from_upload, form, data)
    elif media == "application/json":
        fields, mesh = await run_in_threadpool(_from_json, await request.body())
    else:
        got = f"got {media!r}" if media is not None else "the header is missing"
        message = f"send the STL as multipart/form-data (file, name, units) or JSON as application/json ({got})"
        raise ProblemException(415, "Unsupported Media Type", message, kind="unsupported-media-type",
                               errors=[{"field": "content-type", "in": "header", "type": "media_type",
                                        "message": message}])
    record, data = await run_in_threadpool(_record, fields, mesh)
    try:
        geometry, created = await run_in_threadpool(
            store.create_geometry, tenant, fields.name, record, data, idempotency_key=idempotency_key,
            max_geometries=settings.max_geometries_per_tenant)
    except IdempotencyConflict as exc:
        raise key_reused("geometry", "geometry_id", exc.job.id) from None
    except TooManyGeometries as exc:
        raise too_many_held("Too many geometries", "geometries", exc.held, exc.limit, "too_many_geometries",
                            "RUNOUT_MAX_GEOMETRIES_PER_TENANT") from None
    if not created:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"{GEOMETRIES}/{geometry.id}"
    return geometry_resource(geometry)


@router.get("", response_model=GeometryList, responses={s: PROBLEM for s in (401, 422)},
            summary="The caller's geometries, newest first")
def list_geometries(store: StoreDep, tenant: TenantDep, limit: Limit = 20, cursor: Cursor = None,
                    created_after: CreatedAfter = None, created_before: CreatedBefore = None) -> dict:
    before = decode_cursor(cursor) if cursor is not None else None
    found = store.list_geometries(tenant, limit=limit + 1, before=before,
                                  created_after=timestamp("created_after", created_after),
                                  created_before=timestamp("created_before", created_before))
    page, more = found[:limit], len(found) > limit
    next_cursor = encode_cursor(page[-1]) if more else None
    query = {"limit": limit, "created_after": created_after, "created_before": created_before}
    return {"items": [geometry_resource(g) for g in page], "next_cursor": next_cursor,
            "links": page_links(GEOMETRIES, {k: v for k, v in query.items() if v is not None}, next_cursor)}


GeometryId = Annotated[str, Path(max_length=36, description="A geometry id (UUID4).")]


@router.get("/{geometry_id}", response_model=GeometryResource, responses=READ_ERRORS, summary="One geometry")
def get_geometry(geometry_id: GeometryId, store: StoreDep, tenant: TenantDep) -> dict:
    return geometry_resource(owned_geometry(store, geometry_id, tenant))


@router.get("/{geometry_id}/stl", response_class=Response, summary="The stored mesh: a binary STL in metres",
            responses={200: {"description": "the canonical binary STL (float32 metres; its sha256 is the record's)",
                             "content": {STL_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}}}},
                       **READ_ERRORS})
def get_geometry_stl(geometry_id: GeometryId, store: StoreDep, tenant: TenantDep) -> Response:
    canonical = parse_job_id(geometry_id)
    data = store.geometry_stl(canonical, tenant) if canonical else None
    if data is None:
        raise _not_found(geometry_id)
    return Response(data, media_type=STL_MEDIA_TYPE,
                    headers={"Content-Disposition": f'attachment; filename="{canonical}.stl"'})


@router.delete("/{geometry_id}", status_code=204, response_class=Response, responses=READ_ERRORS,
               summary="Delete a geometry")
def delete_geometry(geometry_id: GeometryId, store: StoreDep, tenant: TenantDep) -> Response:
    geometry = owned_geometry(store, geometry_id, tenant)
    if not store.delete_geometry(geometry.id, tenant):
        raise _not_found(geometry_id)
    return Response(status_code=204)
