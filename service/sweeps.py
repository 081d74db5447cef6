"""`/v1/sweeps` (issue 12, section 1): design charts, run as ordinary jobs like a study's levels.

A sweep is stored as a `sweep` job whose simulations (one per point and seed, from
`runout.sweep.point_requests`) are inserted with it in one transaction and run on the
workers like any other; each child's cost carries its point (`point`: index and values).
The last one to end has the sweep assembled (worker.jobdriver.assemble_claimed_parent)
into sweep.json, sweep.h5 and the charts. Every child is checked against the limits like
a simulation, and the whole sweep against the particle-step limit; a sweep counts once
towards the tenant's active-jobs limit. Its `labels` are stored on it and on its
simulations, its `notify.url` is called once the sweep has ended (service.webhooks).
Reading, listing (label and created filters), cancelling and deleting work as for studies
(service.studies).
"""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas.sweep import SweepRequest
from runout.sweep import point_requests

from .deps import DispatcherDep, SettingsDep, StoreDep, TenantDep
from .parents import (add_list_route, cancel_or_remove, children_within_limits, enqueue_parent, parent_plot,
                      parent_resource, succeeded_parent)
from .resources import SWEEP_H5, SWEEP_JSON, SWEEPS
from .simulations import DELETE_RESPONSES, ERRORS, IdempotencyKey, file_response, get_and_head, owned_job
from .strict import StrictRoute

router = APIRouter(prefix=SWEEPS, tags=["sweeps"], route_class=StrictRoute)
KIND = "sweep"


def _limits_per_point(body: SweepRequest, settings) -> tuple[list[tuple[dict, dict]], dict]:
    """Each point run's request and cost (checked like a simulation, its point in the cost),
    and the sweep's total, checked against the particle-step limit."""
    points = body.points()
    return children_within_limits([(request, {"point": {"index": index, "values": points[index]}})
                                   for index, _, request in point_requests(body)], settings, "sweep", "parameters")


@router.post("", status_code=202, responses=ERRORS, summary="Submit a sweep (design charts)")
def submit_sweep(body: SweepRequest, response: Response, settings: SettingsDep, store: StoreDep,
                 dispatcher: DispatcherDep, tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    return enqueue_parent(store, dispatcher, settings, tenant, body, KIND, _limits_per_point(body, settings),
                          response, idempotency_key)


add_list_route(router, KIND, "sweeps")


@router.get("/{sweep_id}", responses=ERRORS, summary="One sweep: state, progress, its jobs")
def get_sweep(sweep_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep) -> dict:
    return parent_resource(store, owned_job(store, sweep_id, tenant, KIND), settings)


@get_and_head(router, "/{sweep_id}/result", responses=ERRORS, summary="sweep.json")
def get_sweep_result(sweep_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    _, folder = succeeded_parent(store, settings, sweep_id, tenant, KIND)
    return file_response(folder / SWEEP_JSON, media_type="application/json")


@get_and_head(router, "/{sweep_id}/result.h5", responses=ERRORS, summary="sweep.h5")
def get_sweep_h5(sweep_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    sweep, folder = succeeded_parent(store, settings, sweep_id, tenant, KIND)
    return file_response(folder / SWEEP_H5, media_type="application/x-hdf5", filename=f"runout-sweep-{sweep.id}.h5")


@get_and_head(router, "/{sweep_id}/plots/{name}.png", responses=ERRORS, summary="A chart of the sweep")
def get_sweep_plot(sweep_id: str, name: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    return parent_plot(store, settings, sweep_id, tenant, KIND, name)


@router.delete("/{sweep_id}", status_code=202, responses=DELETE_RESPONSES,
               summary="Cancel an active sweep and its jobs; delete an ended one with them")
def delete_sweep(sweep_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    """The sweep or one of its simulations still queued or running: all of them cancelled
    (202, the resource). The sweep and all its simulations ended: removed with every file
    of theirs (204; then 404 for the sweep and each simulation)."""
    return cancel_or_remove(store, settings, owned_job(store, sweep_id, tenant, KIND), tenant)
