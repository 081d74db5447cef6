"""Material cards named by a request (`scene.material.ref`): the card's values filled in
before the body is validated (service.strict), and a card as the API shows it. See
service.materials for the rules."""

from __future__ import annotations

from typing import Any, Callable

from .problems import ProblemException, validation_problem
from .resources import iso
from .store import JobStore, MaterialCard, parse_job_id

MATERIALS = "/v1/materials"

#: Where a submission's scene is: the body itself (simulation, study) or its `scene` (sweep,
#: calibration, prediction, whose `scene` is a whole simulation request).
SCENE_PATHS = (("scene",), ("scene", "scene"))
#: The blocks of scene.contact that make up its law beside rolling and torsion, per model: a
#: request whose inline `model` is not the card's takes none of the card's (its own law wins).
LAW_BLOCKS = ("model", "normal", "tangential", "walls", "hertz_mindlin")


def card_resource(card: MaterialCard) -> dict:
    body = card.body
    content = {name: body[name] for name in ("density_kg_m3", "psd", "contact") if name in body}
    return {"id": card.id, "name": card.name, "content": content, "provenance": body.get("provenance"),
            "labels": card.labels or {}, "created_at": iso(card.created_at),
            "links": {"self": f"{MATERIALS}/{card.id}"}}


def card_record(card: MaterialCard) -> dict:
    """What a request records of the card it names (`scene.material.card`)."""
    resource = card_resource(card)
    return {name: resource[name] for name in ("id", "name", "content", "provenance")}


def _ref_problem(field: str, ref: Any, why: str) -> ProblemException:
    return validation_problem([{"field": field, "in": "body", "type": "material_ref", "message": why,
                                "value": ref if isinstance(ref, str) else None}])


def _resolve_scene(scene: dict, where: str, lookup) -> dict:
    material = scene.get("material")
    if not isinstance(material, dict) or "ref" not in material:
        return scene
    field = f"{where}.material.ref"
    ref = material["ref"]
    if not isinstance(ref, str) or parse_job_id(ref) is None:
        raise _ref_problem(field, ref, "a material card id (a UUID4, as POST /v1/materials returned it)")
    card = lookup(parse_job_id(ref))
    if card is None:  # unknown and someone else's: one answer
        raise _ref_problem(field, ref, f"no material card {ref!r} for this API key")
    record = card_record(card)
    content = record["content"]
    resolved = dict(scene)
    resolved["material"] = {"density_kg_m3": content["density_kg_m3"],
                            **{k: v for k, v in material.items() if k not in ("ref", "card")}, "card": record}
    if "psd" in content:
        particles = scene.get("particles", {})
        if isinstance(particles, dict) and "psd" not in particles:
            resolved["particles"] = {"psd": content["psd"], **particles}
    if "contact" in content:
        contact = scene.get("contact", {})
        if isinstance(contact, dict):
            card_contact = content["contact"]
            card_model = card_contact.get("model") or "linear"
            same_law = (contact.get("model") or card_model) == card_model
            resolved["contact"] = {**{k: v for k, v in card_contact.items() if same_law or k not in LAW_BLOCKS},
                                   **contact}
    return resolved


def resolve_material_refs(body: Any, store: JobStore, tenant: str) -> Any:
    """The parsed body of a submission with every `material.ref` of its scenes replaced by
    the card's values (see above); the very same object without one. 422 naming the ref."""
    lookup = lambda card_id: store.get_material(card_id, tenant)  # noqa: E731
    return rewrite_scenes(body, lambda scene, where: _resolve_scene(scene, where, lookup))


def rewrite_scenes(body: Any, resolve: Callable[[dict, str], dict]) -> Any:
    """`body` with each of its scenes (SCENE_PATHS, and a joint calibration's
    `experiments[i].scene.scene`) replaced by resolve(scene, its dotted path); the very same
    object where resolve changes none."""
    if not isinstance(body, dict):
        return body
    for path in SCENE_PATHS:
        body = _walk(body, path, ".".join(path), resolve)
    experiments = body.get("experiments")
    if isinstance(experiments, list):
        resolved = [_walk(e, ("scene", "scene"), f"experiments[{i}].scene.scene", resolve) if isinstance(e, dict)
                    else e for i, e in enumerate(experiments)]
        if any(r is not e for r, e in zip(resolved, experiments)):
            body = {**body, "experiments": resolved}
    return body


def _walk(node: dict, path: tuple[str, ...], where: str, resolve) -> dict:
    child = node.get(path[0])
    if not isinstance(child, dict):
        return node
    resolved = _walk(child, path[1:], where, resolve) if path[1:] else resolve(child, where)
    return node if resolved is child else {**node, path[0]: resolved}
