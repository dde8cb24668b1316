"""Submission quotas per team and split: at most ``daily`` in any rolling 24 h and ``total`` ever.

used_daily = #{team's submissions on the split with created_at > now - 24 h, counted}
used_total = #{team's submissions on the split, counted}
counted = status != failed, or failed by a time limit.
Failures of the server's making (an evaluator error, a worker lost too often) are refunded;
time-outs are not: a submission slow enough to hit the limit cost the workers the whole limit,
and refunding it let a team with quota 2/2 push 6 uploads through by timing them out. Invalid
uploads never become submissions. A per-team override (set by an admin, audited) replaces the
split's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from evaluator.errors import Problem

from ..models import QuotaOverride, Split, Submission, utcnow
from . import audit
from .errors import InvalidUpload, QuotaExceeded

WINDOW = timedelta(hours=24)
# The failure messages of the time limits (evaluation.failure_message, the worker's on_timeout
# hooks): "... exceeded the soft time limit", "... exceeded the hard time limit of 3 s".
TIMED_OUT = "%exceeded the % time limit%"


def counted_statuses():
    """The condition under which a submission uses quota."""
    return or_(Submission.status != "failed", Submission.error.like(TIMED_OUT))


@dataclass(frozen=True)
class QuotaState:
    daily_limit: int
    total_limit: int
    used_daily: int
    used_total: int

    @property
    def exhausted(self) -> str | None:
        if self.used_total >= self.total_limit:
            return f"total quota reached ({self.used_total}/{self.total_limit} submissions on this split)"
        if self.used_daily >= self.daily_limit:
            return f"daily quota reached ({self.used_daily}/{self.daily_limit} in the last 24 h)"
        return None

    def as_dict(self) -> dict:
        return {"daily_limit": self.daily_limit, "total_limit": self.total_limit,
                "used_daily": self.used_daily, "used_total": self.used_total}


def quota_state(session: Session, team_id: int, split_id: int) -> QuotaState:
    override = session.scalar(select(QuotaOverride).where(QuotaOverride.team_id == team_id, QuotaOverride.split_id == split_id))
    if override is not None:
        daily, total = override.daily_quota, override.total_quota
    else:
        daily, total = session.execute(select(Split.daily_quota, Split.total_quota).where(Split.id == split_id)).one()
    counted = (Submission.team_id == team_id, Submission.split_id == split_id, counted_statuses())
    used_total = session.scalar(select(func.count()).select_from(Submission).where(*counted))
    used_daily = session.scalar(
        select(func.count()).select_from(Submission).where(*counted, Submission.created_at > utcnow() - WINDOW))
    return QuotaState(daily, total, int(used_daily), int(used_total))


def check_quota(session: Session, team_id: int, split_id: int) -> QuotaState:
    state = quota_state(session, team_id, split_id)
    if reason := state.exhausted:
        raise QuotaExceeded(reason)
    return state


def set_override(session: Session, actor_user_id: int | None, team_id: int, split_id: int, daily: int, total: int) -> QuotaOverride:
    problems = [Problem("body", name, str(value), "an integer >= 0") for name, value in (("daily", daily), ("total", total)) if value < 0]
    if problems:
        raise InvalidUpload("invalid quota", problems)
    override = session.scalar(select(QuotaOverride).where(QuotaOverride.team_id == team_id, QuotaOverride.split_id == split_id))
    if override is None:
        override = QuotaOverride(team_id=team_id, split_id=split_id, daily_quota=daily, total_quota=total)
        session.add(override)
    else:
        override.daily_quota, override.total_quota = daily, total
    audit.record(session, actor_user_id, "quota.override", f"team:{team_id} split:{split_id}", daily=daily, total=total)
    session.flush()
    return override
