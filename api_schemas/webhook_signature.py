"""The webhook signature, part of the public contract: service and client share it.

A webhook POST carries `X-Runout-Signature: sha256=<hex>`, the HMAC-SHA256 of its raw body
under the tenant's webhook secret (`runout keys webhook-secret TENANT`).
"""

from __future__ import annotations

import hashlib
import hmac

SIGNATURE_HEADER = "X-Runout-Signature"


def sign(secret: str, body: bytes) -> str:
    """The X-Runout-Signature value of `body`."""
    return "sha256=" + hmac.new(secret.encode(), bytes(body), hashlib.sha256).hexdigest()


def verify(secret: str, body: bytes, header: str | None) -> bool:
    """Whether `header` is the signature of the raw `body` under `secret`; constant-time.
    Check the bytes as received, before parsing the JSON."""
    if not header or not isinstance(body, (bytes, bytearray)):
        return False
    return hmac.compare_digest(sign(secret, body).encode(), header.strip().encode())
