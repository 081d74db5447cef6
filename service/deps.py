"""FastAPI dependencies: settings, job store, dispatcher and the caller's tenant.

`create_app` puts one of each on `app.state`; endpoints receive them through `Depends`,
so tests build an app from their own Settings and nothing reads globals.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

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


# Declares the security scheme in the OpenAPI document (Swagger's Authorize button, code
# generators). It never answers by itself (auto_error=False): get_tenant reads the raw
# header, so a malformed one is a 401 even where anonymous callers are allowed.
bearer = HTTPBearer(auto_error=False, scheme_name="bearerAuth", bearerFormat="rk_<key id>_<secret>",
                    description="An API key (`runout keys create TENANT`) as `Authorization: Bearer <key>`. "
                    "A service started with anonymous access (the local `runout serve` default: "
                    "RUNOUT_ALLOW_ANONYMOUS) also answers requests without the header.")


_TENANT_STATE = "runout_tenant"


def authenticate(request: Request) -> str:
    """The caller's tenant, looked up once a request (StrictRoute asks before it reads the
    body, `get_tenant` after); 401 problem without a valid, unrevoked key."""
    known = request.scope.get(_TENANT_STATE)
    if known is not None:
        return known
    settings, store = get_app_settings(request), get_store(request)
    tenant = auth.tenant_of(store, request.headers.get("authorization"), settings.allow_anonymous)
    if tenant is None:
        raise ProblemException(
            401, "Unauthorized", "send a valid API key as 'Authorization: Bearer <key>' "
            "(create one with `runout keys create TENANT`)", kind="unauthorized",
            headers={"WWW-Authenticate": 'Bearer realm="runout"'})
    request.scope[_TENANT_STATE] = tenant
    return tenant


def get_tenant(
    request: Request,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)] = None,
) -> str:
    """The caller's tenant; 401 problem without a valid, unrevoked key."""
    return authenticate(request)


TenantDep = Annotated[str, Depends(get_tenant)]
