"""FastAPI dependencies: the process runtime and the authenticated principal.

The token is read by :data:`bearer`, an ``HTTPBearer`` security scheme, so the OpenAPI document
declares it (``/docs`` has an Authorize button). It never answers on its own
(``auto_error=False``): a missing or malformed header comes back as ``None`` and
``auth_limits.authenticate`` words the 401 from the header as sent, exactly as before.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .. import auth_limits
from ..services.accounts import Principal
from ..services.errors import Forbidden
from .runtime import Runtime

bearer = HTTPBearer(auto_error=False, scheme_name="token", bearerFormat="pt_...",
                    description="An API token issued by `posetrack-server create-user` (or `issue-token`), sent as "
                                "`Authorization: Bearer pt_...`.")
Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


async def runtime(request: Request) -> Runtime:
    """The dependency. Async on purpose: FastAPI runs a sync dependency in the request thread
    pool, and a leaderboard read (whose route needs nothing else) must not wait for a thread
    while uploads hold them."""
    return runtime_of(request)


def runtime_of(request: Request) -> Runtime:
    return request.app.state.runtime


def _authorization(request: Request, credentials: HTTPAuthorizationCredentials | None) -> str | None:
    """The header to check: the scheme's credentials, or the raw header when the scheme found
    none (absent or malformed: its 401 names which)."""
    if credentials is not None:
        return f"Bearer {credentials.credentials}"
    return request.headers.get("authorization")


def _authenticate(request: Request, authorization: str | None) -> Principal:
    with runtime_of(request).db.read_session() as session:
        return auth_limits.authenticate(session, authorization)


def principal(request: Request, credentials: Credentials) -> Principal:
    return _authenticate(request, _authorization(request, credentials))


def optional_principal(request: Request, credentials: Credentials) -> Principal | None:
    authorization = _authorization(request, credentials)
    return _authenticate(request, authorization) if authorization else None


def admin(request: Request, credentials: Credentials) -> Principal:
    caller = principal(request, credentials)
    if not caller.is_admin:
        raise Forbidden("admin privileges required")
    return caller
