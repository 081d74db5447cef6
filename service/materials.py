"""`/v1/materials` (issue 26, section 4): material cards, and requests that name one.

A card is a named material of a tenant: density, PSD, contact law (walls included) and
where the values came from (api_schemas.materials.MaterialCardRequest). Cards are not
jobs: POST stores one (201; Idempotency-Key as for jobs), GET reads and lists them
(label and created filters, cursor), DELETE removes one (204). Every lookup is by (id,
tenant): someone else's card, an unknown id and a malformed one all answer 404.

A submission (simulation, study, sweep, calibration, prediction) may give
`scene.material` as `{"ref": "<card id>", ...}` (for a sweep, a calibration and a
prediction the scene is `scene.scene`). `resolve_material_refs` rewrites the parsed body
before it is validated (service.strict.StrictRoute, in its worker thread): the card fills
`material.density_kg_m3`, `particles.psd` and the blocks of `contact` (normal, tangential,
rolling, torsion, walls) the request leaves out, inline values winning, and records the
card (id, name, content, provenance) in `material.card`. The resolved request is what is
validated, stored and run, so a deleted card orphans no job and no result. An unknown card
or another tenant's is a 422 naming `<scene>.material.ref`, the same answer for both.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response

from api_schemas.materials import MaterialCardRequest

from .deps import SettingsDep, StoreDep, TenantDep
from .material_refs import MATERIALS, card_resource
from .parents import Cursor, Limit
from .problems import ProblemException, key_reused, not_owned, owned, too_many_held
from .simulations import (ERRORS, CreatedAfter, CreatedBefore, IdempotencyKey, LabelQuery, decode_cursor,
                          encode_cursor, label_filters, page_links, timestamp)
from .store import IdempotencyConflict, JobStore, MaterialCard, TooManyMaterials
from .strict import StrictRoute

router = APIRouter(prefix=MATERIALS, tags=["materials"], route_class=StrictRoute)


def _not_found(card_id: str) -> ProblemException:
    return not_owned("material card", card_id)


def owned_card(store: JobStore, card_id: str, tenant: str) -> MaterialCard:
    return owned(store.get_material, card_id, tenant, "material card")


MaterialId = Annotated[str, Path(max_length=36, description="A material card id (UUID4).")]


@router.post("", status_code=201, responses=ERRORS, summary="Store a material card")
def create_material(body: MaterialCardRequest, response: Response, settings: SettingsDep, store: StoreDep,
                    tenant: TenantDep, idempotency_key: IdempotencyKey = None) -> dict:
    """201 with the card; the same Idempotency-Key with the same body answers the same card."""
    stored = body.model_dump(mode="json", exclude_none=True)
    try:
        card, created = store.create_material(tenant, body.name, stored, labels=body.labels,
                                              idempotency_key=idempotency_key,
                                              max_cards=settings.max_materials_per_tenant)
    except IdempotencyConflict as exc:
        raise key_reused("material card", "material_id", exc.job.id) from None
    except TooManyMaterials as exc:
        raise too_many_held("Too many material cards", "material cards", exc.held, exc.limit, "too_many_materials",
                            "RUNOUT_MAX_MATERIALS_PER_TENANT") from None
    if not created:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"{MATERIALS}/{card.id}"
    return card_resource(card)


@router.get("", responses=ERRORS, summary="The caller's material cards, newest first")
def list_materials(store: StoreDep, tenant: TenantDep, limit: Limit = 20, cursor: Cursor = None,
                   label: LabelQuery = None, created_after: CreatedAfter = None,
                   created_before: CreatedBefore = None) -> dict:
    before = decode_cursor(cursor) if cursor is not None else None
    cards = store.list_materials(tenant, limit=limit + 1, before=before, labels=label_filters(label),
                                 created_after=timestamp("created_after", created_after),
                                 created_before=timestamp("created_before", created_before))
    page, more = cards[:limit], len(cards) > limit
    next_cursor = encode_cursor(page[-1]) if more else None
    query = {"limit": limit, "label": label, "created_after": created_after, "created_before": created_before}
    return {"items": [card_resource(card) for card in page], "next_cursor": next_cursor,
            "links": page_links(MATERIALS, {k: v for k, v in query.items() if v is not None}, next_cursor)}


@router.get("/{material_id}", responses=ERRORS, summary="One material card")
def get_material(material_id: MaterialId, store: StoreDep, tenant: TenantDep) -> dict:
    return card_resource(owned_card(store, material_id, tenant))


@router.delete("/{material_id}", status_code=204, responses=ERRORS, summary="Delete a material card")
def delete_material(material_id: MaterialId, store: StoreDep, tenant: TenantDep) -> Response:
    """204; the jobs that named it keep its content (their `scene.material.card`)."""
    card = owned_card(store, material_id, tenant)
    if not store.delete_material(card.id, tenant):
        raise _not_found(material_id)
    return Response(status_code=204)
