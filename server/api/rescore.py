"""Admin routes of the automatic rescore (services/evaluation/rescore.py): its progress, pause and
resume, and a submission's evaluation history with the GT and evaluator version of each result."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends

from ..services.accounts import Principal
from ..services.errors import NotFound
from ..services.evaluation import get_submission, rescore
from . import schemas
from .deps import admin, runtime
from .errors import json_response
from .runtime import Runtime
from .schemas import ADMIN, COMMON

router = APIRouter(prefix="/api/v1/admin", tags=["admin"], responses={**COMMON, **ADMIN})


@router.get("/rescore", response_model=schemas.RescoreProgress)
def rescore_progress(rt: Annotated[Runtime, Depends(runtime)], _caller: Annotated[Principal, Depends(admin)]):
    """Counts of the current rescore's evaluations by status, per split and in total."""
    return json_response(rescore.progress(rt.db))


@router.post("/rescore/pause", response_model=schemas.RescoreProgress)
def rescore_pause(rt: Annotated[Runtime, Depends(runtime)], caller: Annotated[Principal, Depends(admin)]):
    """No further rescore is queued (the ones already queued or running finish)."""
    return json_response(rescore.set_paused(rt.db, True, caller.user_name))


@router.post("/rescore/resume", response_model=schemas.RescoreProgress)
def rescore_resume(rt: Annotated[Runtime, Depends(runtime)], caller: Annotated[Principal, Depends(admin)]):
    rescore.set_paused(rt.db, False, caller.user_name)
    rescore.feed(rt.db, rt.dispatcher)  # at once, not at the next sweep
    return json_response(rescore.progress(rt.db))


@router.get("/submissions/{submission_id}/evaluations", response_model=list[schemas.EvaluationEntry])
def evaluation_history(submission_id: int, rt: Annotated[Runtime, Depends(runtime)],
                       _caller: Annotated[Principal, Depends(admin)]):
    """Every evaluation of the submission, newest first; ``shown`` marks the one on the board."""
    with rt.db.read_session() as session:
        if get_submission(session, submission_id) is None:
            raise NotFound(f"no submission {submission_id}")
    return json_response(rescore.history(rt.db, submission_id))
