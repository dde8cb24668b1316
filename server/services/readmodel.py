"""Read-only queries of the web pages beyond the leaderboard service: a team's own submissions
(private and cancelled ones included) and the leaderboard versions of a challenge's boards."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select

from ..db import Database
from ..models import Challenge, Split, Submission, Task, as_utc


@dataclass(frozen=True)
class OwnSubmission:
    id: int
    challenge: str
    task: str
    split: str
    method_name: str
    status: str
    public: bool
    created_at: datetime


def team_submissions(db: Database, team_id: int, limit: int = 200) -> list[OwnSubmission]:
    """The team's latest submissions on every split (private and cancelled ones included)."""
    with db.read_session() as session:
        rows = session.execute(
            select(Submission.id, Challenge.slug, Task.kind, Split.name, Submission.method_name, Submission.status,
                   Submission.is_public, Submission.created_at)
            .join(Split, Split.id == Submission.split_id).join(Task, Task.id == Split.task_id)
            .join(Challenge, Challenge.id == Task.challenge_id)
            .where(Submission.team_id == team_id).order_by(Submission.id.desc()).limit(limit)).all()
    return [OwnSubmission(r[0], r[1], r[2], r[3], r[4], r[5], r[6], as_utc(r[7])) for r in rows]


def split_versions(db: Database, challenge: str, split: str) -> dict[str, tuple[int, int]]:
    """{task: (split id, leaderboard_version)} of every task's ``split`` in ``challenge``: one
    indexed query that tells whether any board a page shows has changed."""
    with db.read_session() as session:
        rows = session.execute(
            select(Task.kind, Split.id, Split.leaderboard_version)
            .join(Split, Split.task_id == Task.id).join(Challenge, Challenge.id == Task.challenge_id)
            .where(Challenge.slug == challenge, Split.name == split)).all()
    return {kind: (split_id, version) for kind, split_id, version in rows}
