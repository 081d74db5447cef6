"""API keys: `Authorization: Bearer <key>`, one tenant per key, only hashes stored.

A key is `rk_<id>_<secret>`: the id (public, 12 hex digits) names the key for revocation
and listings; the secret is 32 random bytes. The store keeps sha256(key): keys have full
entropy, so a fast hash is enough and a leaked table reveals no usable key.
"""

from __future__ import annotations

import hashlib
import re
import secrets

from .store import JobStore

KEY_PATTERN = re.compile(r"^rk_([0-9a-f]{12})_[A-Za-z0-9_-]{43}$")
ANONYMOUS_TENANT = "anonymous"
TENANT_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def new_key() -> tuple[str, str]:
    """(key id, full key)."""
    key_id = secrets.token_hex(6)
    return key_id, f"rk_{key_id}_{secrets.token_urlsafe(32)}"


def issue_key(store: JobStore, tenant: str) -> str:
    """Create and store a key for `tenant`; the returned key is shown once, never stored."""
    if not TENANT_PATTERN.fullmatch(tenant):
        raise ValueError(f"tenant must match {TENANT_PATTERN.pattern}: {tenant!r}")
    key_id, key = new_key()
    store.add_api_key(key_id, tenant, hash_key(key))
    return key


def revoke(store: JobStore, key_or_id: str) -> bool:
    """Revoke by full key or by key id; False if nothing unrevoked matched."""
    match = KEY_PATTERN.fullmatch(key_or_id)
    if match:
        return store.revoke_api_key(key_hash=hash_key(key_or_id))
    return store.revoke_api_key(key_id=key_or_id)


def tenant_of(store: JobStore, authorization: str | None, allow_anonymous: bool) -> str | None:
    """The tenant an Authorization header authenticates, or None (reject)."""
    if not authorization:
        return ANONYMOUS_TENANT if allow_anonymous else None
    scheme, _, key = authorization.partition(" ")
    key = key.strip()
    if scheme.lower() != "bearer" or not KEY_PATTERN.fullmatch(key):
        return None
    return store.tenant_for_key_hash(hash_key(key))
