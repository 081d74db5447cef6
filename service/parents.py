"""The read, list and delete routes every parent of simulations has, written once.

A calibration and a prediction answer as a sweep does: the list of the caller's parents
of that kind (service.studies.list_parents: state, labels, created range), one parent,
its result file once succeeded (409 before, 404 for someone else's), a plot from its
plots/ folder, and DELETE (cancel an active one with its children, remove an ended one
with them: service.studies.cancel_or_remove).
`add_parent_routes` registers them on a router with the kind's own path parameter name
(`{calibration_id}`), so the OpenAPI document names it as the routes of studies do.
"""

from __future__ import annotations

import inspect

from fastapi import APIRouter

from . import artifacts
from .deps import SettingsDep, StoreDep, TenantDep
from .problems import ProblemException
from .simulations import DELETE_RESPONSES, ERRORS, file_response, get_and_head, owned_job
from .studies import _resource, _succeeded, add_list_route, cancel_or_remove


def parent_plot(store, settings, job_id: str, tenant: str, kind: str, name: str):
    """plots/<name>.png of the caller's succeeded parent; 404 naming the plots it has."""
    parent, folder = _succeeded(store, settings, job_id, tenant, kind)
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
        return _resource(store, owned_job(store, job_id, tenant, kind), settings)

    def result(job_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
        _, folder = _succeeded(store, settings, job_id, tenant, kind)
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
