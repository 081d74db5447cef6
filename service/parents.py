"""What every parent of simulations (a study, a sweep, a calibration, a prediction) shares.

Submission: its children checked like simulations and against the particle-step limit
all together (children_within_limits, too_large), then stored with it in one transaction
and queued (enqueue_parent). Reading: the list of the caller's parents of a kind
(list_parents: state, labels, created range), one parent (parent_resource), its result
file once succeeded (succeeded_parent: 409 before, 404 for someone else's), a plot from
its plots/ folder, and DELETE (cancel_or_remove: cancel an active one with its children,
remove an ended one with them). A study and a sweep have routes of their own around these;
`add_parent_routes` registers the whole set for a calibration and a prediction, with the
kind's own path parameter name (`{calibration_id}`), so the OpenAPI document names it as
the routes of studies do.
"""

from __future__ import annotations

import inspect
from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from api_schemas import SimulationRequest

from . import artifacts, retention
from .deps import SettingsDep, StoreDep, TenantDep
from .problems import ProblemException
from .resources import study_resource, study_state
from .simulations import (DELETE_RESPONSES, ERRORS, CreatedAfter, CreatedBefore, LabelQuery, State, cost_or_422,
                          decode_cursor, encode_cursor, enqueue, file_response, get_and_head, label_filters, not_ready,
                          notify_or_422, owned_job, remove_ended, timestamp)
from .store import Job, JobStore


def parent_resource(store: JobStore, parent: Job, settings, children: list[Job] | None = None) -> dict:
    """The parent's resource, with its children (read here unless given)."""
    children = store.children(parent.id) if children is None else children
    return study_resource(parent, children, settings.resolved_artifacts_dir)


def succeeded_parent(store: JobStore, settings, parent_id: str, tenant: str, kind: str = "study"):
    """The caller's succeeded parent (a study, a sweep) and its folder; 409 before, 404 not theirs."""
    parent = owned_job(store, parent_id, tenant, kind)
    if parent.state != "succeeded":
        raise not_ready(parent, study_state(parent, store.children(parent.id)))
    return parent, artifacts.job_dir(settings.resolved_artifacts_dir, parent.id)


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
    return parent_resource(store, parent, settings)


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


def list_parents(store: JobStore, settings, tenant: str, kind: str, limit: int, cursor: str | None,
                 state: str | None, label: list[str] | None, created_after: str | None,
                 created_before: str | None) -> dict:
    """One page of the caller's parents of `kind` (studies, sweeps), newest first, filtered
    by state, labels and the created range."""
    before = decode_cursor(cursor) if cursor is not None else None  # "" is no cursor this API returned
    stored_state = "queued" if state == "running" else state  # a running parent is stored queued
    jobs = store.list_jobs(tenant, state=stored_state, kind=kind, limit=limit + 1, before=before,
                           labels=label_filters(label), created_after=timestamp("created_after", created_after),
                           created_before=timestamp("created_before", created_before))
    children = store.children_of([job.id for job in jobs[:limit]])  # one query for the page
    items = [parent_resource(store, job, settings, children[job.id]) for job in jobs[:limit]]
    if state is not None:
        items = [item for item in items if item["state"] == state]
    more = len(jobs) > limit
    return {"items": items, "next_cursor": encode_cursor(jobs[limit - 1]) if more else None}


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
    return JSONResponse(parent_resource(store, store.get_job(parent.id, tenant) or parent, settings), status_code=202)


def parent_plot(store, settings, job_id: str, tenant: str, kind: str, name: str):
    """plots/<name>.png of the caller's succeeded parent; 404 naming the plots it has."""
    parent, folder = succeeded_parent(store, settings, job_id, tenant, kind)
    names = artifacts.plot_names(settings.resolved_artifacts_dir, parent.id)
    if name not in names:
        raise ProblemException(404, "Not Found", f"no plot {name!r}; this {kind} has {', '.join(names) or 'none'}",
                               kind="not-found")
    return file_response(folder / artifacts.PLOTS_DIR / f"{name}.png", media_type="image/png")


def _named(endpoint, param: str, name: str):
    """The endpoint with its `job_id` parameter called `param` (in the path and the schema)."""
    signature = inspect.signature(endpoint)

    def renamed(**kwargs):
        kwargs["job_id"] = kwargs.pop(param)
        return endpoint(**kwargs)

    renamed.__signature__ = signature.replace(parameters=[
        p.replace(name=param) if p.name == "job_id" else p for p in signature.parameters.values()])
    renamed.__name__ = renamed.__qualname__ = name
    renamed.__doc__ = endpoint.__doc__
    return renamed


def add_parent_routes(router: APIRouter, kind: str, plural: str, result_file: str) -> None:
    """GET "" (list), GET /{<kind>_id}, GET (and HEAD) /result and /plots/{name}.png, DELETE."""
    param = f"{kind}_id"
    item = f"/{{{param}}}"

    def one(job_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep) -> dict:
        return parent_resource(store, owned_job(store, job_id, tenant, kind), settings)

    def result(job_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
        _, folder = succeeded_parent(store, settings, job_id, tenant, kind)
        return file_response(folder / result_file, media_type="application/json")

    def plot(job_id: str, name: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
        return parent_plot(store, settings, job_id, tenant, kind, name)

    def delete(job_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
        """Queued or running (or one of its simulations): all of them cancelled (202, the
        resource). Ended with all its simulations: removed with their files (204; then 404)."""
        return cancel_or_remove(store, settings, owned_job(store, job_id, tenant, kind), tenant)

    add_list_route(router, kind, plural)
    router.get(item, responses=ERRORS, summary=f"One {kind}: state, progress, its jobs")(
        _named(one, param, f"get_{kind}"))
    get_and_head(router, item + "/result", responses=ERRORS, summary=result_file)(
        _named(result, param, f"get_{kind}_result"))
    get_and_head(router, item + "/plots/{name}.png", responses=ERRORS, summary=f"A plot of the {kind}")(
        _named(plot, param, f"get_{kind}_plot"))
    router.delete(item, status_code=202, responses=DELETE_RESPONSES,
                  summary=f"Cancel an active {kind} and its jobs; delete an ended one with them")(
        _named(delete, param, f"delete_{kind}"))
