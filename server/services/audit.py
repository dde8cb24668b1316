"""Audit log: one row per administrative or security-relevant action."""

from __future__ import annotations

import orjson
from sqlalchemy.orm import Session

from ..models import AuditEntry


def record(session: Session, actor_user_id: int | None, action: str, target: str, **detail) -> AuditEntry:
    entry = AuditEntry(actor_user_id=actor_user_id, action=action, target=target,
                       detail=orjson.dumps(detail, default=str).decode())
    session.add(entry)
    return entry
