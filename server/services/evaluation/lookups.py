"""Admin look-ups: a submission by id (any id, without a driver error) and a manual re-evaluation."""

from __future__ import annotations

from sqlalchemy.orm import Session

from ...models import OutboxMessage, Submission
from ..errors import Conflict, NotFound
from .queueing import enqueue

MAX_ROW_ID = 2**31 - 1  # INTEGER primary keys (PostgreSQL int4; SQLite takes up to 2**63 - 1)


def get_submission(session: Session, submission_id: int) -> Submission | None:
    """The submission, or None -- also for ids no row can have (a bare lookup of such an id
    raises in the database driver, which would surface as a 500)."""
    if not 0 < submission_id <= MAX_ROW_ID:
        return None
    return session.get(Submission, submission_id)


def reevaluate(session: Session, submission_id: int, *, force: bool = False) -> OutboxMessage | None:
    from ..catalog import current_gt

    submission = get_submission(session, submission_id)
    if submission is None:
        raise NotFound(f"no submission {submission_id}")
    if submission.status == "cancelled" and not force:
        raise Conflict("submission is cancelled; use force to evaluate it anyway")
    return enqueue(session, submission, current_gt(session, submission.split_id), force=force)
