"""Queueing an evaluation: get or create it and add its outbox message in the caller's transaction."""

from __future__ import annotations

from sqlalchemy import event, select, update
from sqlalchemy.orm import Session

import evaluator

from ...models import Evaluation, GtVersion, OutboxMessage, ResultRow, Split, Submission, utcnow

EVALUATOR_VERSION = evaluator.__version__


def enqueue(session: Session, submission: Submission, gt: GtVersion, *, force: bool = False) -> OutboxMessage | None:
    """Get or create the evaluation of ``submission`` on ``gt`` and add its outbox message.

    Returns ``None`` (nothing to do) when that evaluation already finished and ``force`` is off.
    A rescore waiting its turn (``pending``) is queued at once. The caller commits; the message
    is published only after that commit.
    """
    evaluation = session.scalar(select(Evaluation).where(
        Evaluation.submission_id == submission.id, Evaluation.gt_version_id == gt.id,
        Evaluation.evaluator_version == EVALUATOR_VERSION))
    if evaluation is None:
        evaluation = Evaluation(submission_id=submission.id, gt_version_id=gt.id,
                                evaluator_version=EVALUATOR_VERSION, status="queued", attempts=0)
        session.add(evaluation)
        session.flush()
    elif evaluation.status in ("queued", "running") and not force:
        return None  # already on its way
    elif evaluation.status == "finished" and not force:
        return None
    else:
        # A forced re-run, a retry after failure/cancellation, or a pending rescore asked for now:
        # start over, results included.
        session.query(ResultRow).filter(ResultRow.evaluation_id == evaluation.id).delete()
        evaluation.status, evaluation.error, evaluation.claimed_by = "queued", None, None
        evaluation.results_json, evaluation.finished_at, evaluation.attempts = None, None, 0
        if submission.current_evaluation_id == evaluation.id:
            submission.current_evaluation_id = None
            bump_leaderboard(session, submission.split_id)
    if submission.current_evaluation_id is None:
        submission.status, submission.error = "queued", None
    submission.updated_at = utcnow()
    message = OutboxMessage(evaluation_id=evaluation.id, attempts=0)
    session.add(message)
    session.flush()
    return message


def delivery_id(message: OutboxMessage) -> str:
    """The queue message id: a republished outbox row reuses it, so a redelivery can reclaim."""
    return f"outbox-{message.id}"


def bump_leaderboard(session: Session, split_id: int) -> None:
    """Invalidate the split's cached leaderboards: everywhere via the version, here at once."""
    from ..leaderboard import local_change_committed

    session.execute(update(Split).where(Split.id == split_id).values(leaderboard_version=Split.leaderboard_version + 1))
    event.listen(session, "after_commit", local_change_committed, once=True)
