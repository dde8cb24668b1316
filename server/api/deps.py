"""FastAPI dependencies: the process runtime and the authenticated principal."""

from __future__ import annotations

from fastapi import Header, Request

from .. import auth_limits
from ..services.accounts import Principal
from ..services.errors import Forbidden
from .runtime import Runtime


def runtime(request: Request) -> Runtime:
    return request.app.state.runtime


def principal(request: Request, authorization: str | None = Header(default=None)) -> Principal:
    rt = runtime(request)
    with rt.db.read_session() as session:
        return auth_limits.authenticate(session, authorization)


def optional_principal(request: Request, authorization: str | None = Header(default=None)) -> Principal | None:
    if not authorization:
        return None
    return principal(request, authorization)


def admin(request: Request, authorization: str | None = Header(default=None)) -> Principal:
    caller = principal(request, authorization)
    if not caller.is_admin:
        raise Forbidden("admin privileges required")
    return caller
