"""`/v1/calibrations` and `/v1/predictions` (issue 12 §2-3): parents of child simulations.

A calibration is stored as a `calibration` job with the first round of forward runs that
the state machine proposes (runout.calibration.propose) as its children, inserted in one
transaction; each later round is added by the job driver when the round before has ended
(service.calibration_jobs). A spec of experiments (issue 28) runs each experiment's scene,
of any kind, as its children (each child's item names its experiment). Every child is
checked against the limits like a simulation, and so is every experiment's scene at every
corner of the prior range; the whole budget (max_runs runs at the dearest of those)
against the particle-step limit. A calibration counts once
towards the tenant's active-jobs limit.

`POST /v1/calibrations/{id}/predictions` runs a target scene at posterior draws x seeds of a
succeeded calibration: a `prediction` job with all its children inserted at once, read at
`/v1/predictions/{id}`. Both take `labels` and `notify` at their top level, as a sweep
does: the labels are stored on the parent and on every run of it, the webhook is called
once the parent has ended (service.webhooks). Reading, listing (label and created
filters), cancelling and deleting work as for sweeps (service.parents).
"""

from __future__ import annotations

import json

from fastapi import APIRouter, Response

from api_schemas.calibration import CalibrationRequest, PredictionRequest

from .calibration_jobs import (CALIBRATION, CALIBRATION_JSON, PREDICTION, PREDICTION_JSON, calibration_requests,
                               prediction_requests, prior_corners)
from .deps import DispatcherDep, SettingsDep, StoreDep, TenantDep
from .parents import add_parent_routes, children_within_limits, enqueue_parent, succeeded_parent, too_large
from .problems import validation_problem
from .simulations import ERRORS, IdempotencyKey, cost_or_422
from .strict import StrictRoute

router = APIRouter(prefix="/v1/calibrations", tags=["calibrations"], route_class=StrictRoute)
predictions = APIRouter(prefix="/v1/predictions", tags=["calibrations"], route_class=StrictRoute)


def _budget_within_limits(body: CalibrationRequest, settings) -> tuple[list[tuple[dict, dict]], dict]:
    """The first round's children (each admitted like a simulation), and the calibration's
    cost: budget.max_runs runs at the dearest of the first round and the prior's corners,
    refused (naming budget.max_runs) above the particle-step limit."""
    from runout.calibration import propose

    first = propose(body, [])
    children, _ = children_within_limits(calibration_requests(body, first.items), settings, "calibration",
                                         "budget.max_runs")
    dearest = max([cost for _, cost in children] + [cost_or_422(r, settings).as_dict() for r, _ in prior_corners(body)],
                  key=lambda cost: cost["particle_steps"])
    runs = body.budget.max_runs
    total = {"particle_steps": dearest["particle_steps"] * runs,
             "estimated_wall_time_s": dearest["estimated_wall_time_s"] * runs, "jobs": runs, "round": first.round}
    too_large(total, settings, "calibration", "budget.max_runs")
    return children, total


@router.post("", status_code=202, responses=ERRORS, summary="Submit a calibration (parameters from lab measurements)")
def submit_calibration(body: CalibrationRequest, response: Response, settings: SettingsDep, store: StoreDep,
                       dispatcher: DispatcherDep, tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    return enqueue_parent(store, dispatcher, settings, tenant, body, CALIBRATION, _budget_within_limits(body, settings),
                          response, idempotency_key)


@router.post("/{calibration_id}/predictions", status_code=202, responses=ERRORS,
             summary="Predict a target scene with the calibration's uncertainty")
def submit_prediction(calibration_id: str, body: PredictionRequest, response: Response, settings: SettingsDep,
                      store: StoreDep, dispatcher: DispatcherDep, tenant: TenantDep,
                      idempotency_key: IdempotencyKey = None) -> dict:
    """The target scene at `posterior_samples` draws of the (succeeded) calibration's
    posterior, each at `seeds_per_sample` seeds; 409 before the calibration has succeeded."""
    from runout.calibration.prediction import check_paths, prediction_items

    parent, folder = succeeded_parent(store, settings, calibration_id, tenant, CALIBRATION)
    calibration = json.loads((folder / CALIBRATION_JSON).read_text())
    problems = check_paths(calibration, body)
    if problems:
        raise validation_problem([{"field": "scene", "in": "body", "type": "parameter_path", "message": m}
                                  for m in problems])
    admitted = children_within_limits(prediction_requests(body, prediction_items(calibration, body)),
                                      settings, "prediction", "posterior_samples")
    request = {"calibration_id": parent.id, "calibration_parameters": calibration["parameters"],
               "prediction": body.model_dump(mode="json", exclude_none=True)}
    return enqueue_parent(store, dispatcher, settings, tenant, body, PREDICTION, admitted, response, idempotency_key,
                          stored=request)


add_parent_routes(router, CALIBRATION, "calibrations", CALIBRATION_JSON)
add_parent_routes(predictions, PREDICTION, "predictions", PREDICTION_JSON)
