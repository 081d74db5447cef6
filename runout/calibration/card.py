"""The material card a calibration estimates (issue 28 §1; the cards of issue 26).

The card's content is what `POST /v1/materials` takes (api_schemas.materials): the density,
PSD and contact law of the first experiment's scene with the estimates filled in (every
experiment shares the material: the parameters are paths into each of them). A parameter
path maps to the card by dropping the request's prefix: `scene.contact.rolling.friction` ->
`contact.rolling.friction`, `scene.material.density_kg_m3` -> `density_kg_m3`,
`scene.particles.psd.*` -> `psd.*`; any other path (a geometry, a run setting) is not a card
field and is listed in `not_in_card`. The provenance is a card's: source "calibration",
`calibration_id` (the service's calibration id, filled in by the service), and the 95 %
intervals by card path. What a card cannot hold (the experiments and their measurements,
the posterior draws) is beside it in calibration.json's `material_card`.
"""

from __future__ import annotations

import json

from api_schemas.calibration import CalibrationRequest

#: A request path's prefix -> the card's.
PREFIXES = (("scene.contact.", "contact."), ("scene.particles.psd.", "psd."),
            ("scene.material.density_kg_m3", "density_kg_m3"))


def card_path(path: str) -> str | None:
    """The card's dotted path of a request path, or None when the card has no such field."""
    for prefix, card in PREFIXES:
        if path == prefix or (prefix.endswith(".") and path.startswith(prefix)):
            return card + path[len(prefix):] if prefix.endswith(".") else card
    return None


def card_content(scene: dict) -> dict:
    """A request's density, PSD and contact law as a card's content (validated as a card's)."""
    from api_schemas.materials import MaterialCardContent

    body = scene["scene"]
    content = {"density_kg_m3": body["material"]["density_kg_m3"], "psd": body["particles"]["psd"],
               "contact": body["contact"]}
    return MaterialCardContent.model_validate(content).model_dump(mode="json", exclude_none=True)


def _material_of(scene: dict, paths: list[str]) -> str:
    """The scene's material with the calibrated paths left out, as text (to compare experiments)."""
    body = json.loads(json.dumps(scene["scene"]))
    for path in paths:
        *parents, last = path.split(".")[1:]
        node = body
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
            if node is None:
                break
        if isinstance(node, dict):
            node.pop(last, None)
    material = {k: v for k, v in (body.get("material") or {}).items() if k in ("density_kg_m3",)}
    return json.dumps([material, (body.get("particles") or {}).get("psd"), body.get("contact")], sort_keys=True)


def material_card(spec: CalibrationRequest, parameters: list[dict], scenes: list[dict], samples: int,
                  warnings: list[str], calibration_id: str | None = None) -> dict | None:
    """calibration.json's `material_card` (see the module docstring); appends a warning when
    the experiments' materials differ beyond the calibrated parameters."""
    experiments = spec.experiment_list()
    paths = [p["path"] for p in parameters]
    try:
        content = card_content(scenes[0])
    except (KeyError, TypeError, ValueError) as exc:
        warnings.append(f"material card: the first experiment's material is not a card's ({exc}); no card")
        return None
    first = _material_of(scenes[0], paths)
    differ = [e.name for e, scene in zip(experiments[1:], scenes[1:]) if _material_of(scene, paths) != first]
    if differ:
        warnings.append(f"material card: the material (density, PSD, contact) of {', '.join(differ)} differs from "
                        f"{experiments[0].name}'s beyond the calibrated parameters; the card holds "
                        f"{experiments[0].name}'s")
    rows, intervals, missing = [], {}, []
    for p in parameters:
        where = card_path(p["path"])
        if where is None:
            missing.append(p["path"])
            continue
        rows.append({"card_path": where, "path": p["path"], "estimate": p["estimate"],
                     "interval_68": p["interval_68"], "interval_95": p["interval_95"]})
        intervals[where] = p["interval_95"]
    provenance = {"source": "calibration", "intervals": intervals}
    if calibration_id is not None:
        provenance["calibration_id"] = calibration_id
    names = ", ".join(e.name for e in experiments)
    return {"id": None, "name": f"calibrated on {names}"[:100], "content": content, "provenance": provenance,
            "calibration": {"id": calibration_id,
                            "experiments": [{"name": e.name, "kind": e.kind,
                                             "measurements": [m.model_dump(mode="json", exclude_none=True)
                                                              for m in e.measurements]} for e in experiments]},
            "parameters": rows,
            "posterior_samples": {"in": "calibration.json#/posterior_samples", "count": samples,
                                  "columns": [card_path(p) or p for p in paths]},
            "not_in_card": missing}


def with_calibration_id(result: dict, calibration_id: str) -> dict:
    """calibration.json's card naming the calibration that made it (the service's id)."""
    card = result.get("material_card")
    if card is not None:
        card["calibration"]["id"] = calibration_id
        card["provenance"]["calibration_id"] = calibration_id
    return result
