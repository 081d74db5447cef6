"""`/v1/studies` (issue 5): one scene on a ladder of time steps, run as ordinary jobs.

A study is stored as a `study` job whose simulations (one per level and seed, from
`runout.study.level_requests`) are inserted with it in one transaction and run on the
workers like any other; the last one to end has the study assembled
(worker.jobdriver.assemble_claimed_study) into study.json, study.h5 and
work_precision.png. A study counts once towards the tenant's active-jobs limit.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from api_schemas import SimulationRequest, StudyRequest
from runout.study import level_requests

from . import artifacts, retention
from .deps import DispatcherDep, SettingsDep, StoreDep, TenantDep
from .problems import ProblemException
from .resources import STUDIES, STUDY_H5, STUDY_JSON, WORK_PRECISION, study_resource, study_state
from .simulations import (DELETE_RESPONSES, ERRORS, CreatedAfter, CreatedBefore, IdempotencyKey, LabelQuery, State,
                          cost_or_422, decode_cursor, encode_cursor, enqueue, file_response, get_and_head,
                          label_filters, not_ready, notify_or_422, owned_job, remove_ended, timestamp)
from .store import Job, JobStore
from .strict import StrictRoute

router = APIRouter(prefix=STUDIES, tags=["studies"], route_class=StrictRoute)


def _resource(store: JobStore, study: Job, settings, children: list[Job] | None = None) -> dict:
    children = store.children(study.id) if children is None else children
    return study_resource(study, children, settings.resolved_artifacts_dir)


def _limits_per_level(body: StudyRequest, settings) -> tuple[list[tuple[dict, dict]], dict]:
    """Each level's request and cost (checked like a simulation), and the study's total."""
    return children_within_limits([(request, {}) for _, _, request in level_requests(body)], settings,
                                  "study", "levels_dt_fraction_of_tc")


def children_within_limits(requests: list[tuple[SimulationRequest, dict]], settings, what: str,
                           field: str) -> tuple[list[tuple[dict, dict]], dict]:
    """The children of a parent (a study's levels, a sweep's point runs): each one's request
    and cost (checked like a simulation, `extra` added to the cost), and the parent's total,
    refused (naming `field`) above the particle-step limit."""
    children, total = [], {"particle_steps": 0, "estimated_wall_time_s": 0.0, "jobs": 0}
    for request, extra in requests:
        estimate = cost_or_422(request, settings).as_dict()
        child = request.as_json()
        child.pop("notify", None)  # the parent's webhook is the parent's; its children keep its labels
        children.append((child, {**estimate, **extra}))
        total["particle_steps"] += estimate["particle_steps"]
        total["estimated_wall_time_s"] += estimate["estimated_wall_time_s"]
        total["jobs"] += 1
    too_large(total, settings, what, field)
    return children, total


def too_large(total: dict, settings, what: str, field: str) -> None:
    """The 422 of a parent whose children's particle-steps, all together, exceed the limit."""
    if total["particle_steps"] > settings.max_particle_steps:
        message = (f"particle-steps of the whole {what}: estimated {total['particle_steps']:.4g}, "
                   f"allowed at most {settings.max_particle_steps:.4g}")
        raise ProblemException(422, f"{what.capitalize()} too large", message, kind="limits-exceeded",
                               estimate=total, errors=[{"field": field, "in": "body", "message": message,
                                                        "type": "limit_exceeded"}])


def enqueue_parent(store: JobStore, dispatcher, settings, tenant: str, body, kind: str,
                   admitted: tuple[list[tuple[dict, dict]], dict], response: Response,
                   idempotency_key: str | None, stored: dict | None = None) -> dict:
    """Store a parent (a study, a sweep, a calibration, a prediction) with its children and
    queue them: `admitted` is (children, total) as children_within_limits gives them,
    `stored` the request as kept (default: the validated `body` as JSON). Its labels and
    webhook are the top level of `body` (the webhook's URL checked first: 422 naming
    notify.url). Its resource."""
    children, total = admitted
    notify_url = notify_or_422(body, settings, store, tenant)
    parent = enqueue(store, dispatcher, settings, tenant, body.model_dump(mode="json", exclude_none=True)
                     if stored is None else stored, total, response, idempotency_key, kind=kind,
                     children=children, labels=body.labels, notify_url=notify_url)
    return _resource(store, parent, settings)


@router.post("", status_code=202, responses=ERRORS, summary="Submit an error-against-run-time study")
def submit_study(body: StudyRequest, response: Response, settings: SettingsDep, store: StoreDep,
                 dispatcher: DispatcherDep, tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    return enqueue_parent(store, dispatcher, settings, tenant, body, "study", _limits_per_level(body, settings),
                          response, idempotency_key)


Limit = Annotated[int, Query(ge=1, le=100)]
Cursor = Annotated[str | None, Query(max_length=200)]


def add_list_route(router: APIRouter, kind: str, plural: str) -> None:
    """GET "" of a parent's collection: one page of the caller's parents of `kind`, newest
    first, filtered by state, labels and the created range (list_parents)."""
    def listing(settings: SettingsDep, store: StoreDep, tenant: TenantDep, limit: Limit = 20, cursor: Cursor = None,
                state: State | None = None, label: LabelQuery = None, created_after: CreatedAfter = None,
                created_before: CreatedBefore = None) -> dict:
        return list_parents(store, settings, tenant, kind, limit, cursor, state, label, created_after, created_before)

    listing.__name__ = listing.__qualname__ = f"list_{plural}"
    router.get("", responses=ERRORS, summary=f"The caller's {plural}, newest first")(listing)


add_list_route(router, "study", "studies")


def list_parents(store: JobStore, settings, tenant: str, kind: str, limit: int, cursor: str | None,
                 state: str | None, label: list[str] | None, created_after: str | None,
                 created_before: str | None) -> dict:
    """One page of the caller's parents of `kind` (studies, sweeps), newest first, filtered
    by state, labels and the created range."""
    before = decode_cursor(cursor) if cursor else None
    stored_state = "queued" if state == "running" else state  # a running parent is stored queued
    jobs = store.list_jobs(tenant, state=stored_state, kind=kind, limit=limit + 1, before=before,
                           labels=label_filters(label), created_after=timestamp("created_after", created_after),
                           created_before=timestamp("created_before", created_before))
    children = store.children_of([job.id for job in jobs[:limit]])  # one query for the page
    items = [_resource(store, job, settings, children[job.id]) for job in jobs[:limit]]
    if state is not None:
        items = [item for item in items if item["state"] == state]
    more = len(jobs) > limit
    return {"items": items, "next_cursor": encode_cursor(jobs[limit - 1]) if more else None}


@router.get("/{study_id}", responses=ERRORS, summary="One study: state, progress, its jobs")
def get_study(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep) -> dict:
    return _resource(store, owned_job(store, study_id, tenant, "study"), settings)


def _succeeded(store: JobStore, settings, study_id: str, tenant: str, kind: str = "study"):
    """The caller's succeeded parent (a study, a sweep) and its folder; 409 before, 404 not theirs."""
    study = owned_job(store, study_id, tenant, kind)
    if study.state != "succeeded":
        raise not_ready(study, study_state(study, store.children(study.id)))
    return study, artifacts.job_dir(settings.resolved_artifacts_dir, study.id)


@get_and_head(router, "/{study_id}/result", responses=ERRORS, summary="study.json")
def get_study_result(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    _, folder = _succeeded(store, settings, study_id, tenant)
    return file_response(folder / STUDY_JSON, media_type="application/json")


@get_and_head(router, "/{study_id}/result.h5", responses=ERRORS, summary="study.h5")
def get_study_h5(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    study, folder = _succeeded(store, settings, study_id, tenant)
    return file_response(folder / STUDY_H5, media_type="application/x-hdf5",
                         filename=f"runout-study-{study.id}.h5")


@get_and_head(router, "/{study_id}/plots/{name}.png", responses=ERRORS, summary="The work-precision plot")
def get_study_plot(study_id: str, name: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    _, folder = _succeeded(store, settings, study_id, tenant)
    if name != WORK_PRECISION:
        raise ProblemException(404, "Not Found", f"no plot {name!r}; a study has {WORK_PRECISION!r}",
                               kind="not-found")
    return file_response(folder / f"{WORK_PRECISION}.png", media_type="image/png")


@router.delete("/{study_id}", status_code=202, responses=DELETE_RESPONSES,
               summary="Cancel an active study and its jobs; delete an ended one with them")
def delete_study(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    """The study or one of its simulations still queued or running: all of them cancelled
    (202, the resource). The study and all its simulations ended: removed with every file
    of theirs (204; then 404 for the study and each simulation)."""
    return cancel_or_remove(store, settings, owned_job(store, study_id, tenant, "study"), tenant)


def cancel_or_remove(store: JobStore, settings, parent: Job, tenant: str):
    """DELETE of a parent (a study, a sweep): its family cancelled while any of it is active
    (202, the resource), else removed with its files (204)."""
    jobs = retention.family(store, parent)
    if retention.ended(jobs):
        return remove_ended(store, settings, parent, tenant)
    for job in jobs:
        store.request_cancel(job.id, tenant)
    for late in store.children(parent.id)[len(jobs) - 1:]:  # a calibration's round added before its cancel
        store.request_cancel(late.id, tenant)
    return JSONResponse(_resource(store, store.get_job(parent.id, tenant) or parent, settings), status_code=202)
