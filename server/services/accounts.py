"""Users, teams and API tokens. A token is ``pt_`` + 43 url-safe characters (256 bits); only its
SHA-256 is stored (a fast hash is enough for random high-entropy secrets), and it is shown once."""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from ..models import ApiToken, Team, User, utcnow
from . import audit
from .errors import Conflict, Unauthorized
from .errors import NotFound as NotFoundError

TOKEN_PREFIX = "pt_"


@dataclass(frozen=True)
class Principal:
    """The authenticated caller of a request."""

    user_id: int
    user_name: str
    team_id: int
    team_name: str
    is_admin: bool


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def get_or_create_team(session: Session, name: str) -> Team:
    team = session.scalar(select(Team).where(Team.name == name))
    if team is None:
        team = Team(name=name)
        session.add(team)
        session.flush()
    return team


def issue_token(session: Session, user: User, nbytes: int = 32) -> str:
    token = TOKEN_PREFIX + secrets.token_urlsafe(nbytes)
    session.add(ApiToken(user_id=user.id, token_hash=hash_token(token), prefix=token[:10]))
    audit.record(session, user.id, "token.issue", f"user:{user.name}", prefix=token[:10])
    return token


def create_user(session: Session, name: str, team_name: str, *, admin: bool = False, nbytes: int = 32) -> tuple[User, str]:
    """Create a user in ``team_name`` (created when new); returns the user and their first token."""
    if session.scalar(select(User).where(User.name == name)) is not None:
        raise Conflict(f"user {name!r} already exists")
    team = get_or_create_team(session, team_name)
    user = User(name=name, team_id=team.id, is_admin=admin)
    session.add(user)
    session.flush()
    audit.record(session, None, "user.create", f"user:{name}", team=team_name, admin=admin)
    return user, issue_token(session, user, nbytes)


def get_or_create_user(session: Session, name: str, team_name: str, *, admin: bool = False) -> tuple[User, str | None]:
    """For the demo: the existing user (no new token) or a new one with its token."""
    user = session.scalar(select(User).where(User.name == name))
    if user is not None:
        return user, None
    return create_user(session, name, team_name, admin=admin)


def revoke_tokens(session: Session, user_name: str, prefix: str | None = None) -> int:
    """Revoke the user's active tokens (only those starting with ``prefix``, or that one token
    when ``prefix`` is a whole token); audited.
    Takes effect on the next request: every request re-checks its token against the database."""

    user = session.scalar(select(User).where(User.name == user_name))
    if user is None:
        raise NotFoundError(f"no user {user_name!r}")
    tokens = session.scalars(select(ApiToken).where(ApiToken.user_id == user.id, ApiToken.revoked_at.is_(None))).all()
    if prefix is not None and len(prefix) > len(TOKEN_PREFIX) + 10:  # a whole token: match its hash
        revoked = [t for t in tokens if t.token_hash == hash_token(prefix)]
    else:
        revoked = [t for t in tokens if prefix is None or t.prefix.startswith(prefix)]
    now = utcnow()
    for token in revoked:
        token.revoked_at = now
    audit.record(session, None, "token.revoke", f"user:{user_name}", prefixes=[t.prefix for t in revoked])
    return len(revoked)


def authenticate(session: Session, authorization: str | None) -> Principal:
    """Resolve ``Authorization: Bearer TOKEN``; 401 when absent, malformed, unknown or revoked."""
    if not authorization:
        raise Unauthorized("missing Authorization header; expected 'Bearer TOKEN'")
    scheme, _, token = authorization.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise Unauthorized("malformed Authorization header; expected 'Bearer TOKEN'")
    row = session.execute(
        select(ApiToken.revoked_at, User.id, User.name, User.is_admin, Team.id, Team.name)
        .join(User, User.id == ApiToken.user_id)
        .join(Team, Team.id == User.team_id)
        .where(ApiToken.token_hash == hash_token(token.strip()))
    ).first()
    if row is None or row[0] is not None:
        raise Unauthorized("invalid or revoked token")
    return Principal(user_id=row[1], user_name=row[2], is_admin=row[3], team_id=row[4], team_name=row[5])
