"""The API contract: a pydantic model for every response body, the error body every route
shares, and which error statuses each kind of route can answer, with real example bodies.

Routes return ``errors.json_response`` (orjson: NaN becomes null, as in the evaluator's files),
so these models describe the bodies rather than build them; ``tests/test_api_contract.py`` and
the schemathesis run of ``tests/test_security_fuzz.py`` check that the bodies the server sends
validate against them. Every model forbids undeclared fields (``additionalProperties: false``),
so a field added to a body without its model fails those tests.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ProblemBody(Body):
    """One problem: the file (an upload's member name, ``form``, ``query`` ...), the JSON path or
    field, what was found and what was expected."""

    file: str
    path: str
    found: str
    expected: str


class ErrorBody(Body):
    """The error format of every route (server/api/errors.py); ``errors`` is empty when there is
    nothing more to say than ``detail``."""

    detail: str
    errors: list[ProblemBody]


# Real bodies of this server (docs/participants.md "Errors and exit codes" lists the same).
_EXAMPLES: dict[int, tuple[str, dict]] = {
    400: ("The body could not be parsed as the form it declares (e.g. multipart without its boundary)",
          {"detail": "Missing boundary in multipart.", "errors": []}),
    401: ("No, a malformed, an unknown or a revoked token (header `WWW-Authenticate: Bearer`)",
          {"detail": "missing Authorization header; expected 'Bearer TOKEN'", "errors": []}),
    403: ("Not allowed: an admin route, another team's submission, or withheld test GT",
          {"detail": "admin privileges required", "errors": []}),
    404: ("No such challenge, task, split, submission or team (another team's private submission "
          "reads the same), or a path with control characters",
          {"detail": "no split nope/pose-tracking/test", "errors": []}),
    409: ("Conflicts with the submission's state, or an Idempotency-Key reused for another upload",
          {"detail": "submission 1 is finished; only queued or running ones can be cancelled", "errors": []}),
    413: ("Larger than the server's upload limit (GET .../splits/{split} tells it)",
          {"detail": "upload exceeds the limit of 150000 bytes", "errors": []}),
    422: ("Invalid request: every problem of the query, path, form or body, each with file, path, found and "
          "expected",
          {"detail": "invalid request", "errors": [{"file": "query", "path": "limit", "found": "'ten'", "expected":
                                                    "Input should be a valid integer, unable to parse string as an "
                                                    "integer"}]}),
    429: ("Quota used up, write rate exceeded, or too many failed token checks from this address "
          "(`Retry-After` then says when to retry)",
          {"detail": "daily quota reached (2/2 in the last 24 h)", "errors": []}),
    503: ("The database is briefly unreachable; nothing was stored (`Retry-After: 5`)",
          {"detail": "database unavailable; nothing was stored, retry in a few seconds",
           "errors": [{"file": "server", "path": "database", "found": "OperationalError",
                       "expected": "a reachable database"}]}),
}


def errors(*codes: int, examples: dict[int, tuple[str, dict]] | None = None) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries of the given error statuses: the error body with its example
    (``examples``: a route's own description and example of a status)."""
    chosen = {**_EXAMPLES, **(examples or {})}
    return {code: {"model": ErrorBody, "description": chosen[code][0],
                   "content": {"application/json": {"example": chosen[code][1]}},
                   **({"headers": _HEADERS[code]} if code in _HEADERS else {})} for code in codes}


def _header(description: str, required: bool = False, example: str = "") -> dict:
    return {"description": description, "required": required,
            "schema": {"type": "string", **({"example": example} if example else {})}}


_HEADERS = {
    401: {"WWW-Authenticate": _header("always `Bearer`", required=True, example="Bearer")},
    429: {"Retry-After": _header("seconds until a retry can succeed (failed-token limit)", example="42")},
    503: {"Retry-After": _header("seconds to wait before retrying", required=True, example="5")},
}
# The upload's 202: a retry with the same Idempotency-Key returns the first upload's submission.
REPLAYED = {"Idempotent-Replayed": _header("`true` when this answer replays an earlier upload with the same "
                                           "Idempotency-Key (nothing new was stored or counted)", example="true")}


# An upload that does not validate: every problem, in the evaluator's words.
UPLOAD_INVALID = {422: (
    "The upload does not validate against the split's GT, breaks an archive rule, or a form field is missing or "
    "malformed: every problem, each naming the file (the member of the zip), the JSON path, what was found and what "
    "was expected. Nothing is stored; no quota is used",
    {"detail": "3 validation error(s) in the submission",
     "errors": [{"file": "000101_mpii_test.json", "path": "annotations[0].keypoints", "found": "a list of 50 item(s)",
                 "expected": "a list of 51 numbers (17 x [x, y, v])"}]})}


# What every API route can answer whatever it does: a body that is not the form it declares
# (400), a query or form with control characters or bad values (422), a path with control
# characters (404), an oversized body (413), the database briefly down (503). Routes add their
# own statuses to these.
COMMON = errors(400, 404, 413, 422, 503)
AUTHENTICATED = errors(401, 429)  # a route with a token: a bad one, or too many bad ones
ADMIN = {**AUTHENTICATED, **errors(403)}


# --- public ---------------------------------------------------------------------------------

class Health(Body):
    status: str = Field(description="'ok', or 'error' when a part is down (then HTTP 503)")
    database: str = Field(description="'ok' or 'error: EXCEPTION'")
    broker: str = Field(description="'ok', 'embedded' (no broker), or 'error: ...' (the last background ping)")


class TaskSplits(Body):
    task: str
    splits: list[str]


class ChallengeInfo(Body):
    slug: str
    title: str
    tasks: list[TaskSplits]


class Quota(Body):
    daily_limit: int
    total_limit: int
    used_daily: int = Field(description="submissions counted in the last 24 h")
    used_total: int


class SubmissionAccepted(Body):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"id": 2, "status": "queued"}]})

    id: int
    status: str = Field(description="'queued'; a replayed Idempotency-Key returns the first upload's current status")


class SubmissionView(Body):
    id: int
    status: str = Field(description="queued, running, finished, failed or cancelled")
    error: str | None = Field(description="why the evaluation failed (status 'failed')")
    results: dict[str, Any] | None = Field(description="the evaluator's result document (with per_sequence) once "
                                                       "an evaluation finished; during a rescore the previous one")
    challenge: str
    task: str
    split: str
    method_name: str
    team: str
    is_baseline: bool
    public: bool
    created_at: str = Field(description="upload time, ISO 8601 UTC")


class Cancelled(Body):
    id: int
    status: str = Field(description="'cancelled'")


class LeaderboardColumn(Body):
    key: str = Field(description="the key in rows[].metrics, the CSV header and sort=")
    label: str
    title: str
    lower_is_better: bool
    digits: int = Field(description="decimals the page shows")
    ci: bool = Field(description="rows[].ci95 holds its 95% bootstrap interval")


class LeaderboardRow(Body):
    rank: int = Field(description="ties share a rank")
    submission_id: int
    method_name: str
    team: str
    is_baseline: bool
    description: str
    paper_url: str
    code_url: str
    extra_data: str = Field(description="extra training data the team declared")
    submitted_at: str = Field(description="upload time, ISO 8601 UTC")
    evaluator_version: str = Field(description="evaluator version that computed the numbers shown")
    gt_version: str = Field(description="first 12 hex digits of the content hash of the GT they were computed on")
    metrics: dict[str, float | None] = Field(description="every metric column of the task (columns[].key); null "
                                                         "when the evaluator reported none")
    ci95: dict[str, list[float | None] | None] = Field(description="[low, high] of each column with an interval")
    per_joint: dict[str, dict[str, float | None]] = Field(description="the per-joint metric's value per joint")


class Leaderboard(Body):
    challenge: str
    task: str
    split: str
    sort: str = Field(description="KEY:asc or KEY:desc")
    headline: list[str] = Field(description="the metric columns read straight from the results")
    lower_is_better: list[str]
    columns: list[LeaderboardColumn]
    rows: list[LeaderboardRow]


# --- admin ----------------------------------------------------------------------------------

class Reevaluation(Body):
    id: int
    status: str
    queued: bool = Field(description="false when an evaluation with the current GT and evaluator exists (no force)")


class Hidden(Body):
    id: int
    hidden: bool


class TeamQuota(Quota):
    team: str


class AuditEntryBody(Body):
    id: int
    at: str
    actor_user_id: int | None
    action: str
    target: str
    detail: dict[str, Any]


class RescoreCounts(Body):
    pending: int
    queued: int
    running: int
    finished: int
    failed: int
    cancelled: int


class RescoreSplit(RescoreCounts):
    challenge: str
    task: str
    split: str


class RescoreProgress(Body):
    evaluator_version: str
    paused: bool
    changed_at: str | None
    changed_by: str | None
    done: bool
    total: RescoreCounts
    splits: list[RescoreSplit]


class EvaluationEntry(Body):
    evaluation_id: int
    status: str
    shown: bool = Field(description="the evaluation whose numbers the board shows")
    rescore: bool
    evaluator_version: str
    gt_version: str
    gt_current: bool
    error: str | None
    created_at: str | None
    finished_at: str | None
