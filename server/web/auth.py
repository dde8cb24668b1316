"""Who is looking at a page: a Bearer header (scripts) or the HttpOnly ``pt_token`` cookie set
by the token form (browsers). No token means anonymous, which sees public results only."""

from __future__ import annotations

from fastapi import Request

from .. import auth_limits
from ..services.accounts import Principal
from ..services.errors import Unauthorized

COOKIE = "pt_token"


def token_of(request: Request) -> str | None:
    header = request.headers.get("authorization")
    if header:
        scheme, _, token = header.partition(" ")
        return token.strip() if scheme.lower() == "bearer" and token.strip() else None
    return request.cookies.get(COOKIE) or None


def check_token(runtime, token: str) -> Principal:
    """The principal of ``token``; raises Unauthorized with the API's message when it is not valid."""
    with runtime.db.read_session() as session:
        return auth_limits.authenticate(session, f"Bearer {token}")


def page_principal(runtime, request: Request) -> Principal | None:
    """The signed-in principal, or None; a stale or revoked cookie simply reads as signed out."""
    token = token_of(request)
    if not token:
        return None
    try:
        return check_token(runtime, token)
    except Unauthorized:
        return None
