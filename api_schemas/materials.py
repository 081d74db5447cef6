"""Material cards (issue 26, section 4): a named material stored by the service, per tenant.

`MaterialCardRequest` is the body of `POST /v1/materials`: a name, the content a request's
`scene.material`, `scene.particles.psd` and `scene.contact` take (validated by the scene's
own models, so a card's values are valid exactly where inline ones are), its provenance
(entered by hand, or the calibration that estimated it, with its intervals) and labels.
A request's `scene.material` may then be `{"ref": "<card id>", ...}`; the service fills the
card in (inline values win) and records it as `scene.material.card` (MaterialCardRecord).
"""

from __future__ import annotations

from pydantic import Field

from .metadata import Labels
from .scene import MaterialCardContent, MaterialCardRecord, MaterialProvenance

__all__ = ["MaterialCardContent", "MaterialCardRecord", "MaterialCardRequest", "MaterialProvenance"]


class MaterialCardRequest(MaterialCardContent):
    """Body of `POST /v1/materials`."""

    name: str = Field(min_length=1, max_length=100, description="The card's name (1 to 100 characters; "
                      "not unique: the id names a card).")
    provenance: MaterialProvenance = Field(default_factory=lambda: MaterialProvenance(source="manual"),
                                           description='Where the values came from; default {"source": "manual"}.')
    labels: Labels | None = None

    def content(self) -> dict:
        """The card's content as JSON: density_kg_m3, and psd and contact when given."""
        return self.model_dump(mode="json", exclude_none=True, include={"density_kg_m3", "psd", "contact"})
