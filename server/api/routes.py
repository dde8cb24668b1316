"""Public and participant routes under ``/api/v1`` plus ``/health``."""

from __future__ import annotations

import asyncio
import contextvars
import time
from typing import Annotated

from fastapi import APIRouter, Depends, File, Form, Header, Query, Request, UploadFile
from fastapi.responses import Response

from ..headers import accepts_gzip
from ..services import catalog, quotas, submissions
from ..services.accounts import Principal
from ..services.errors import NotFound
from ..services.leaderboard import available_tasks, sortable
from ..tasks import SPECS
from . import intake, schemas
from .deps import optional_principal, principal, runtime
from .errors import json_response
from .runtime import Runtime
from .schemas import AUTHENTICATED, COMMON, errors

router = APIRouter(tags=["public"])
api = APIRouter(prefix="/api/v1", tags=["public"], responses=COMMON)
ZIP = {"content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}},
       "description": "The split's GT files as a zip"}
CSV = {"content": {"text/csv": {"schema": {"type": "string"}, "example": "rank,submission_id,method_name,...\n"}},
       "description": "The board: ?format=json as below, ?format=csv the same columns as CSV"}


def _leaderboard_description() -> str:
    keys = "; ".join(f"**{s.name}**: {', '.join(f'`{k}`' for k in sortable(s.name))} (default `{s.headline}`)"
                     for s in SPECS)
    return ("Public, evaluated submissions of one split, ranked by the task's headline metric; ties share a "
            "rank, the earlier submission first. Every column the leaderboard page shows is in both formats: "
            "the method card, every metric column, each column's 95% bootstrap interval (CSV: `KEY.ci95_low`, "
            "`KEY.ci95_high`), the per-joint values (CSV: `METRIC.JOINT`), and the evaluator and GT version of "
            f"the numbers. `sort=KEY`, `KEY:asc` or `KEY:desc` takes any of them: {keys}.")


@router.get("/health", summary="Database and broker reachability", response_model=schemas.Health,
            responses={503: {"model": schemas.Health, "description": "the database or the broker is down"}})
def health(rt: Annotated[Runtime, Depends(runtime)]):
    from sqlalchemy import text

    body, healthy = {"status": "ok"}, True
    try:
        with rt.db.read_session() as session:
            session.execute(text("SELECT 1"))
        body["database"] = "ok"
    except Exception as exc:  # noqa: BLE001 - health reports, it does not raise
        body["database"], healthy = f"error: {type(exc).__name__}", False
    try:
        body["broker"] = rt.dispatcher.ping()
    except Exception as exc:  # noqa: BLE001
        body["broker"], healthy = f"error: {type(exc).__name__}", False
    if not healthy:
        body["status"] = "error"
    return json_response(body, 200 if healthy else 503)


@api.get("/challenges", summary="Challenges with their tasks and splits", response_model=list[schemas.ChallengeInfo])
def list_challenges(rt: Annotated[Runtime, Depends(runtime)]):
    with rt.db.read_session() as session:
        return json_response(catalog.list_challenges(session))


@api.get("/challenges/{challenge}/tasks/{task}/splits/{split}/gt", summary="Download val GT (test GT is withheld)",
         response_class=Response, responses={200: ZIP, **errors(403)})
def download_gt(challenge: str, task: str, split: str, rt: Annotated[Runtime, Depends(runtime)]):
    with rt.db.read_session() as session:
        ref = catalog.find_split(session, challenge, task, split)
        body = catalog.gt_archive(session, rt.settings, ref)
    return Response(body, media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="{challenge}-{task}-{split}-gt.zip"'})


@api.get("/challenges/{challenge}/tasks/{task}/splits/{split}/quota", summary="The caller's team quota",
         response_model=schemas.Quota, responses=AUTHENTICATED)
def quota(challenge: str, task: str, split: str, rt: Annotated[Runtime, Depends(runtime)],
          caller: Annotated[Principal, Depends(principal)]):
    with rt.db.read_session() as session:
        ref = catalog.find_split(session, challenge, task, split)
        return json_response(quotas.quota_state(session, caller.team_id, ref.split_id).as_dict())


@api.post("/challenges/{challenge}/tasks/{task}/splits/{split}/submissions", status_code=202,
          summary="Upload a submission (.zip of per-sequence JSON files, or one JSON file)",
          response_model=schemas.SubmissionAccepted,
          responses={202: {"headers": schemas.REPLAYED}, **AUTHENTICATED, **errors(403, 409),
                     **errors(422, examples=schemas.UPLOAD_INVALID)})
async def submit(challenge: str, task: str, split: str, rt: Annotated[Runtime, Depends(runtime)],
           caller: Annotated[Principal, Depends(principal)],
           file: Annotated[UploadFile, File(description=".zip of per-sequence JSON files, or one .json")],
           method_name: Annotated[str, Form(examples=["My tracker"])],
           description: Annotated[str, Form(examples=["top-down detector + greedy IoU tracking"])] = "",
           paper_url: Annotated[str, Form(examples=["https://example.org/paper.pdf"])] = "",
           code_url: Annotated[str, Form(examples=["https://example.org/code"])] = "",
           extra_data: Annotated[str, Form(description="extra training data used", examples=["COCO"])] = "",
           public: Annotated[bool, Form(description="false: only your team and the hosts see it")] = True,
           is_baseline: Annotated[bool, Form(description="admins only: a reference submission")] = False,
           idempotency_key: Annotated[str | None, Header(description="Retries with the same key return the "
                                                          "submission the first upload created")] = None):
    rt.limiter.check(f"user:{caller.user_id}")
    card = submissions.MethodCard(method_name, description, paper_url, code_url, extra_data, public)

    def accept():
        if rt.settings.resolved_intake_processes > 0:  # everything but receiving it, in an intake process
            return intake.accept(rt.settings, caller, (challenge, task, split), file.file, file.filename or "upload",
                                 card, is_baseline=is_baseline, idempotency_key=idempotency_key)
        with rt.db.read_session() as session:
            ref = catalog.find_split(session, challenge, task, split)
        return submissions.accept_upload(rt.db, rt.settings, rt.dispatcher, caller, ref, file.file,
                                         file.filename or "upload", card, is_baseline=is_baseline,
                                         idempotency_key=idempotency_key)

    accepted = await asyncio.get_running_loop().run_in_executor(rt.upload_pool, contextvars.copy_context().run,
                                                                accept)
    return json_response({"id": accepted.id, "status": accepted.status}, 202,
                         headers={"Idempotent-Replayed": "true"} if accepted.replayed else None)


@api.get("/submissions/{submission_id}", summary="Status and results of a submission",
         response_model=schemas.SubmissionView, responses=AUTHENTICATED,
         openapi_extra={"security": [{}]})  # FastAPI appends it: token optional, anonymous callers see public ones
def get_submission(submission_id: int, rt: Annotated[Runtime, Depends(runtime)],
                   caller: Annotated[Principal | None, Depends(optional_principal)]):
    return json_response(submissions.submission_view(rt.db, submission_id, caller))


@api.delete("/submissions/{submission_id}", summary="Cancel a queued or running submission",
            response_model=schemas.Cancelled, responses={**AUTHENTICATED, **errors(403, 409)})
def cancel_submission(submission_id: int, rt: Annotated[Runtime, Depends(runtime)],
                      caller: Annotated[Principal, Depends(principal)]):
    rt.limiter.check(f"user:{caller.user_id}")
    return json_response(submissions.cancel(rt.db, submission_id, caller))


def _task_kinds(rt: Runtime, challenge: str) -> list[str]:
    with rt.db.read_session() as session:
        return sorted({kind for kind, _ in available_tasks(session, challenge)})


@api.get("/challenges/{challenge}/leaderboard", summary="Ranked public results (JSON or CSV)",
         response_model=schemas.Leaderboard, responses={200: CSV}, description=_leaderboard_description())
async def leaderboard(challenge: str, request: Request, rt: Annotated[Runtime, Depends(runtime)],
                      task: Annotated[str | None, Query(description="the task; default: the first of the "
                                                                     "challenge's tasks by name")] = None,
                      split: str = "test",
                      sort: Annotated[str | None, Query(description="KEY, KEY:asc or KEY:desc (keys above)",
                                                        examples=["mota", "mpjpe:asc"])] = None,
                      format: Annotated[str, Query(pattern="^(json|csv)$")] = "json"):
    # Cache hits within the staleness bound rarely get here (ServingApp serves them,
    # re-checking in the background); this serves the rest the same way. Anything that needs the
    # database runs on the board pool, never on the event loop. With no body within the bound
    # the reader waits for the re-check, and for a second one if the running re-check began too
    # long before this request to satisfy the bound.
    started = time.monotonic()
    loop = asyncio.get_running_loop()
    if task is None:
        kinds = await loop.run_in_executor(rt.board_pool, _task_kinds, rt, challenge)
        if not kinds:
            raise NotFound(f"no challenge {challenge!r} with tasks")
        task = kinds[0]
    boards = rt.leaderboards
    gzipped = accepts_gzip(", ".join(request.headers.getlist("accept-encoding")))
    body = boards.serve(rt.board_pool, rt.db, challenge, task, split, sort, format, gzipped=gzipped)
    if body is None:
        body, packed, checked = await asyncio.wrap_future(boards.refresh(rt.board_pool, rt.db, challenge, task,
                                                                         split, sort, format))
        if checked < started - boards.stale:  # a refresh that began too long before this request
            body, packed, _ = await asyncio.wrap_future(boards.refresh(rt.board_pool, rt.db, challenge, task,
                                                                       split, sort, format))
        body = packed if gzipped else body
    return Response(body, headers=dict((k.decode(), v.decode()) for k, v in board_headers(challenge, task, split,
                                                                                          format, gzipped)))


def board_headers(challenge: str, task: str, split: str, fmt: str, gzipped: bool) -> list[tuple[bytes, bytes]]:
    """The headers of a leaderboard response but its length, the same from the route and from
    ServingApp's cache hits. ``Vary`` on every one: a cache in between keeps the two encodings apart."""
    headers = [(b"content-type", b"text/csv; charset=utf-8" if fmt == "csv" else b"application/json"),
               (b"vary", b"Accept-Encoding")]
    if gzipped:
        headers.append((b"content-encoding", b"gzip"))
    if fmt == "csv":
        headers.append((b"content-disposition", f'attachment; filename="{challenge}-{task}-{split}.csv"'.encode()))
    return headers
