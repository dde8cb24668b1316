"""Admin routes: re-evaluate, hide, quota overrides, audit log. Every action writes an audit row."""

from __future__ import annotations

from typing import Annotated

import orjson
from fastapi import APIRouter, Depends
from pydantic import BaseModel, Field
from sqlalchemy import select

from ..models import AuditEntry, Team, as_utc
from ..services import catalog, quotas, submissions
from ..services.accounts import Principal
from ..services.errors import NotFound
from . import schemas
from .deps import admin, runtime
from .errors import json_response
from .runtime import Runtime
from .schemas import ADMIN, COMMON

router = APIRouter(prefix="/api/v1/admin", tags=["admin"], responses={**COMMON, **ADMIN})


class HideBody(BaseModel):
    hidden: bool = True


class QuotaBody(BaseModel):
    challenge: str
    task: str
    split: str
    daily: int = Field(ge=0)
    total: int = Field(ge=0)


@router.post("/submissions/{submission_id}/reevaluate", status_code=202, response_model=schemas.Reevaluation)
def reevaluate(submission_id: int, rt: Annotated[Runtime, Depends(runtime)],
               caller: Annotated[Principal, Depends(admin)], force: bool = False):
    """Evaluate against the current GT and evaluator version (a no-op if done, unless ``force``)."""
    return json_response(submissions.reevaluate(rt.db, rt.dispatcher, submission_id, caller, force=force), 202)


@router.post("/submissions/{submission_id}/hide", response_model=schemas.Hidden)
def hide(submission_id: int, body: HideBody, rt: Annotated[Runtime, Depends(runtime)],
         caller: Annotated[Principal, Depends(admin)]):
    return json_response(submissions.set_hidden(rt.db, submission_id, body.hidden, caller))


@router.put("/teams/{team}/quota", response_model=schemas.TeamQuota)
def set_quota(team: str, body: QuotaBody, rt: Annotated[Runtime, Depends(runtime)],
              caller: Annotated[Principal, Depends(admin)]):
    with rt.db.session() as session:
        team_id = session.scalar(select(Team.id).where(Team.name == team))
        if team_id is None:
            raise NotFound(f"no team {team!r}")
        ref = catalog.find_split(session, body.challenge, body.task, body.split)
        quotas.set_override(session, caller.user_id, team_id, ref.split_id, body.daily, body.total)
        state = quotas.quota_state(session, team_id, ref.split_id)
    return json_response({"team": team, **state.as_dict()})


@router.get("/audit", response_model=list[schemas.AuditEntryBody])
def audit_log(rt: Annotated[Runtime, Depends(runtime)], _caller: Annotated[Principal, Depends(admin)],
              limit: int = 100):
    with rt.db.read_session() as session:
        entries = session.scalars(select(AuditEntry).order_by(AuditEntry.id.desc()).limit(min(max(limit, 1), 1000))).all()
        return json_response([{"id": e.id, "at": as_utc(e.at).isoformat(), "actor_user_id": e.actor_user_id,
                               "action": e.action, "target": e.target, "detail": orjson.loads(e.detail)}
                              for e in entries])
