"""`/v1/studies` (issue 5): one scene on a ladder of time steps, run as ordinary jobs.

A study is stored as a `study` job whose simulations (one per level and seed, from
`runout.study.level_requests`) are inserted with it in one transaction and run on the
workers like any other; the last one to end has the study assembled
(worker.jobdriver.assemble_claimed_study) into study.json, study.h5 and
work_precision.png. A study counts once towards the tenant's active-jobs limit.
"""

from __future__ import annotations

from fastapi import APIRouter, Response

from api_schemas import StudyRequest
from runout.study import level_requests

from .deps import DispatcherDep, SettingsDep, StoreDep, TenantDep
from .parents import (add_list_route, cancel_or_remove, children_within_limits, enqueue_parent, parent_resource,
                      succeeded_parent)
from .problems import ProblemException
from .resources import STUDIES, STUDY_H5, STUDY_JSON, WORK_PRECISION
from .simulations import DELETE_RESPONSES, ERRORS, IdempotencyKey, file_response, get_and_head, owned_job
from .strict import StrictRoute

router = APIRouter(prefix=STUDIES, tags=["studies"], route_class=StrictRoute)


def _limits_per_level(body: StudyRequest, settings) -> tuple[list[tuple[dict, dict]], dict]:
    """Each level's request and cost (checked like a simulation), and the study's total."""
    return children_within_limits([(request, {}) for _, _, request in level_requests(body)], settings,
                                  "study", "levels_dt_fraction_of_tc")


@router.post("", status_code=202, responses=ERRORS, summary="Submit an error-against-run-time study")
def submit_study(body: StudyRequest, response: Response, settings: SettingsDep, store: StoreDep,
                 dispatcher: DispatcherDep, tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    return enqueue_parent(store, dispatcher, settings, tenant, body, "study", _limits_per_level(body, settings),
                          response, idempotency_key)


add_list_route(router, "study", "studies")


@router.get("/{study_id}", responses=ERRORS, summary="One study: state, progress, its jobs")
def get_study(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep) -> dict:
    return parent_resource(store, owned_job(store, study_id, tenant, "study"), settings)


@get_and_head(router, "/{study_id}/result", responses=ERRORS, summary="study.json")
def get_study_result(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    _, folder = succeeded_parent(store, settings, study_id, tenant)
    return file_response(folder / STUDY_JSON, media_type="application/json")


@get_and_head(router, "/{study_id}/result.h5", responses=ERRORS, summary="study.h5")
def get_study_h5(study_id: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    study, folder = succeeded_parent(store, settings, study_id, tenant)
    return file_response(folder / STUDY_H5, media_type="application/x-hdf5",
                         filename=f"runout-study-{study.id}.h5")


@get_and_head(router, "/{study_id}/plots/{name}.png", responses=ERRORS, summary="The work-precision plot")
def get_study_plot(study_id: str, name: str, settings: SettingsDep, store: StoreDep, tenant: TenantDep):
    _, folder = succeeded_parent(store, settings, study_id, tenant)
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
