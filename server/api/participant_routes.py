"""Routes a participant's tools need beyond the core API (``posetrack-submit`` uses them):
who am I (``login`` checks its token), my quotas on every split, my submissions, and what a
split expects of an upload (its GT's protocol and content hash, so ``validate`` can check
offline with the same rules as the server and cache the val GT it downloads)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends

from ..services import catalog, quotas
from ..services.accounts import Principal
from ..services.errors import NotFound
from ..services.readmodel import team_submissions
from .deps import principal, runtime
from .errors import json_response
from .runtime import Runtime
from .schemas import AUTHENTICATED, COMMON, Body, Quota

router = APIRouter(prefix="/api/v1", tags=["participant"], responses=COMMON)

class Me(Body):
    user: str
    team: str
    is_admin: bool


class SplitQuota(Quota):
    challenge: str
    task: str
    split: str


class OwnSubmission(Body):
    id: int
    challenge: str
    task: str
    split: str
    method_name: str
    status: str
    public: bool
    created_at: str


class GtInfo(Body):
    content_hash: str
    protocol: str
    num_sequences: int


class UploadLimits(Body):
    max_upload_bytes: int
    max_zip_members: int
    max_uncompressed_bytes: int
    max_compression_ratio: float


class SplitInfo(Body):
    challenge: str
    task: str
    split: str
    gt_public: bool
    gt: GtInfo | None
    upload_limits: UploadLimits


@router.get("/me", response_model=Me, responses=AUTHENTICATED, summary="The caller's user name, team and admin flag")
def me(caller: Annotated[Principal, Depends(principal)]):
    return json_response({"user": caller.user_name, "team": caller.team_name, "is_admin": caller.is_admin})


@router.get("/me/quotas", response_model=list[SplitQuota], responses=AUTHENTICATED, summary="The caller's team quota on every split")
def my_quotas(rt: Annotated[Runtime, Depends(runtime)], caller: Annotated[Principal, Depends(principal)]):
    out = []
    with rt.db.read_session() as session:
        for challenge in catalog.list_challenges(session):
            for task in challenge["tasks"]:
                for split in task["splits"]:
                    ref = catalog.find_split(session, challenge["slug"], task["task"], split)
                    state = quotas.quota_state(session, caller.team_id, ref.split_id)
                    out.append({"challenge": ref.challenge, "task": ref.task, "split": ref.split, **state.as_dict()})
    return json_response(out)


@router.get("/me/submissions", response_model=list[OwnSubmission], responses=AUTHENTICATED,
            summary="The caller's team's latest submissions (private and cancelled ones included)")
def my_submissions(rt: Annotated[Runtime, Depends(runtime)], caller: Annotated[Principal, Depends(principal)]):
    return json_response([
        {"id": s.id, "challenge": s.challenge, "task": s.task, "split": s.split, "method_name": s.method_name,
         "status": s.status, "public": s.public, "created_at": s.created_at.isoformat()}
        for s in team_submissions(rt.db, caller.team_id)])


@router.get("/challenges/{challenge}/tasks/{task}/splits/{split}", response_model=SplitInfo,
            summary="What an upload to this split is checked against (GT protocol and hash, upload limits)")
def split_info(challenge: str, task: str, split: str, rt: Annotated[Runtime, Depends(runtime)]):
    settings = rt.settings
    with rt.db.read_session() as session:
        ref = catalog.find_split(session, challenge, task, split)
        try:
            gt = catalog.current_gt(session, ref.split_id)
            gt_info = {"content_hash": gt.content_hash, "protocol": gt.protocol, "num_sequences": gt.num_sequences}
        except NotFound:
            gt_info = None
    return json_response({
        "challenge": ref.challenge, "task": ref.task, "split": ref.split, "gt_public": ref.gt_public, "gt": gt_info,
        "upload_limits": {"max_upload_bytes": settings.max_upload_bytes, "max_zip_members": settings.max_zip_members,
                          "max_uncompressed_bytes": settings.max_uncompressed_bytes,
                          "max_compression_ratio": settings.max_compression_ratio}})
