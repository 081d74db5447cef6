"""Key management as the CLI uses it (`runout keys create|revoke|list`, `runout serve`)."""

from __future__ import annotations

import os
from contextlib import closing
from pathlib import Path

from . import auth
from .settings import Settings
from .store import ApiKey, JobStore
from .store_open import open_store

LOCAL_TENANT = "local"


def store_for(settings: Settings) -> JobStore:
    """The job store the settings name (the one place that opens it from settings)."""
    return open_store(settings.resolved_store_url, schema=settings.store_schema)


def create_key(settings: Settings, tenant: str) -> str:
    """A new key for `tenant` (printed once; only its hash is stored)."""
    with closing(store_for(settings)) as store:
        return auth.issue_key(store, tenant)


def revoke_key(settings: Settings, key_or_id: str) -> bool:
    """Revoke a key given whole or by its id (the 12 hex digits after `rk_`)."""
    with closing(store_for(settings)) as store:
        return auth.revoke(store, key_or_id)


def rotate_webhook_secret(settings: Settings, tenant: str) -> str:
    """Create or replace `tenant`'s webhook signing secret (service.webhooks); the new one."""
    from .webhooks import rotate_secret

    with closing(store_for(settings)) as store:
        return rotate_secret(store, tenant)


def list_keys(settings: Settings, tenant: str | None = None) -> list[ApiKey]:
    with closing(store_for(settings)) as store:
        return store.list_api_keys(tenant)


def ensure_local_key(settings: Settings) -> tuple[str, bool]:
    """The embedded default's key in data_dir/local-api-key, created on first start.

    Returns (key, created). A key file whose key was revoked is replaced."""
    path: Path = settings.local_key_path
    store = store_for(settings)
    try:
        if path.is_file():
            key = path.read_text().strip()
            if auth.tenant_of(store, f"Bearer {key}", allow_anonymous=False) is not None:
                return key, False
        key = auth.issue_key(store, LOCAL_TENANT)
    finally:
        store.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path.with_suffix(".tmp"), os.O_CREAT | os.O_WRONLY | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key + "\n")
    os.replace(path.with_suffix(".tmp"), path)
    return key, True
