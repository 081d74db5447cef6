"""FastAPI dependencies: settings, job store, dispatcher and the caller's tenant.

`create_app` puts one of each on `app.state`; endpoints receive them through `Depends`,
so tests build an app from their own Settings and nothing reads globals.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, Request

from . import auth
from .dispatch import CeleryDispatcher, EmbeddedDispatcher
from .problems import ProblemException
from .settings import Settings
from .store import JobStore


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> JobStore:
    return request.app.state.store


def get_dispatcher(request: Request) -> EmbeddedDispatcher | CeleryDispatcher:
    return request.app.state.dispatcher


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
DispatcherDep = Annotated[EmbeddedDispatcher | CeleryDispatcher, Depends(get_dispatcher)]


def get_tenant(
    settings: SettingsDep,
    store: StoreDep,
    authorization: Annotated[str | None, Header(description="`Bearer <API key>`")] = None,
) -> str:
    """The caller's tenant; 401 problem without a valid, unrevoked key."""
    tenant = auth.tenant_of(store, authorization, settings.allow_anonymous)
    if tenant is None:
        raise ProblemException(
            401, "Unauthorized", "send a valid API key as 'Authorization: Bearer <key>' "
            "(create one with `runout keys create TENANT`)", kind="unauthorized",
            headers={"WWW-Authenticate": 'Bearer realm="runout"'})
    return tenant


TenantDep = Annotated[str, Depends(get_tenant)]
