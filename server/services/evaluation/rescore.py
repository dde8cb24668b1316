"""Automatic rescoring: every finished submission whose shown result is out of date is evaluated
again in the background, oldest first, without ever holding back new uploads.

Out of date (:func:`plan`): the shown evaluation is on a GT version that is no longer the split's
current one (``load-gt`` with changed files), or on an evaluator version whose major.minor is
older than this process's (patch bumps never change a number: docs/versioning.md). ``plan`` runs
inside ``load-gt``'s transaction and when a worker starts; it creates one ``pending`` evaluation
per stale submission, with this process's ``queueing.EVALUATOR_VERSION`` (the unique (submission, GT, evaluator) key makes that at most once).

Priority is by admission, not by queue (:func:`feed`): a pending rescore is queued only while no
upload evaluation is queued or running, and at most ``RESCORE_IN_FLIGHT`` at a time; workers
feed after every job and every sweep. So an upload waits behind at most one rescore job that had
already started (none when a worker is idle), uploads arriving in a stream pause the rescore
entirely, and the same rule holds for Celery and the embedded worker, with no second queue.

The leaderboard keeps showing the previous result until the new one is recorded (``claims``
switches ``current_evaluation_id`` only then); the previous evaluation stays in the submission's
history with its GT and evaluator versions. A failed rescore keeps the previous result.
"""

from __future__ import annotations

import logging

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, aliased

from ...db import Database
from ...models import (
    STATUSES,
    Challenge,
    Evaluation,
    GtVersion,
    OutboxMessage,
    RescoreControl,
    Split,
    Submission,
    Task,
    as_utc,
    utcnow,
)
from . import queueing

log = logging.getLogger(__name__)

RESCORE_IN_FLIGHT = 1
ACTIVE = ("queued", "running")


def minor_key(version: str) -> tuple[int, int]:
    """(major, minor) of "MAJOR.MINOR.PATCH"; versions that do not parse sort first."""
    try:
        major, minor = version.split(".")[:2]
        return int(major), int(minor)
    except ValueError:
        return (-1, -1)


def _control(session: Session) -> RescoreControl:
    """The control row, write-locked for this transaction (a no-op UPDATE: a row lock on
    PostgreSQL, the database write lock on SQLite), so planners and feeders take turns."""
    if session.execute(update(RescoreControl).where(RescoreControl.id == 1).values(id=1)).rowcount == 0:
        session.add(RescoreControl(id=1, paused=False))
        session.flush()
    return session.get(RescoreControl, 1)


def plan(session: Session, split_ids: list[int] | None = None) -> int:
    """Create the pending rescores of stale finished submissions (of ``split_ids``, or all);
    returns how many. The caller commits."""
    _control(session)
    shown = aliased(Evaluation)
    current = aliased(GtVersion)
    query = (select(Submission.id, shown.gt_version_id, shown.evaluator_version, current.id)
             .join(shown, shown.id == Submission.current_evaluation_id)
             .join(current, (current.split_id == Submission.split_id) & current.is_current.is_(True))
             .where(Submission.status == "finished"))
    if split_ids is not None:
        query = query.where(Submission.split_id.in_(split_ids))
    newest = minor_key(queueing.EVALUATOR_VERSION)
    stale = [(submission_id, gt_id) for submission_id, shown_gt, shown_version, gt_id in session.execute(query)
             if shown_gt != gt_id or minor_key(shown_version) < newest]
    if not stale:
        return 0
    existing = set(session.execute(select(Evaluation.submission_id, Evaluation.gt_version_id).where(
        Evaluation.evaluator_version == queueing.EVALUATOR_VERSION,
        Evaluation.submission_id.in_([submission_id for submission_id, _ in stale]))).all())
    created = [Evaluation(submission_id=submission_id, gt_version_id=gt_id, evaluator_version=queueing.EVALUATOR_VERSION,
                          status="pending", attempts=0, is_rescore=True)
               for submission_id, gt_id in stale if (submission_id, gt_id) not in existing]
    session.add_all(created)
    session.flush()
    if created:
        log.info("rescore planned for %d submission(s) (evaluator %s)", len(created), queueing.EVALUATOR_VERSION)
    return len(created)


def plan_all(db: Database) -> int:
    with db.session() as session:
        return plan(session)


def feed(db: Database, dispatcher) -> int:
    """Queue the oldest pending rescores when no upload waits; returns how many went out."""
    from ..outbox import publish

    with db.session() as session:
        if _control(session).paused:
            return 0
        counts = dict(session.execute(select(Evaluation.is_rescore, func.count()).where(Evaluation.status.in_(ACTIVE))
                                      .group_by(Evaluation.is_rescore)).all())
        slots = RESCORE_IN_FLIGHT - counts.get(True, 0)
        if counts.get(False, 0) or slots <= 0:
            return 0  # uploads first; one rescore at a time
        pending = session.execute(
            select(Evaluation, Submission.status).join(Submission, Submission.id == Evaluation.submission_id)
            .where(Evaluation.status == "pending").order_by(Submission.created_at, Submission.id).limit(slots)).all()
        messages = []
        for evaluation, submission_status in pending:
            if submission_status != "finished":  # cancelled or re-evaluated meanwhile
                evaluation.status, evaluation.finished_at = "cancelled", utcnow()
                continue
            evaluation.status = "queued"
            messages.append(OutboxMessage(evaluation_id=evaluation.id, attempts=0))
        session.add_all(messages)
        session.flush()
        ids = [message.id for message in messages]
    return publish(db, dispatcher, ids) if ids else 0


def set_paused(db: Database, paused: bool, actor: str) -> dict:
    from .. import audit

    with db.session() as session:
        control = _control(session)
        control.paused, control.changed_at, control.changed_by = paused, utcnow(), actor
        audit.record(session, None, "rescore.pause" if paused else "rescore.resume", "rescore", by=actor)
    return progress(db)


def progress(db: Database) -> dict:
    """The current rescore: its evaluations (current GT, this evaluator version) by status, per
    split and in total, and whether it is paused."""
    with db.read_session() as session:
        control = session.get(RescoreControl, 1)
        rows = session.execute(
            select(Challenge.slug, Task.kind, Split.name, Evaluation.status, func.count())
            .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
            .join(Split, Split.id == GtVersion.split_id).join(Task, Task.id == Split.task_id)
            .join(Challenge, Challenge.id == Task.challenge_id)
            .where(Evaluation.is_rescore.is_(True), GtVersion.is_current.is_(True),
                   Evaluation.evaluator_version == queueing.EVALUATOR_VERSION)
            .group_by(Challenge.slug, Task.kind, Split.name, Evaluation.status)).all()
    statuses = ("pending", *STATUSES)
    splits: dict[tuple, dict] = {}
    for challenge, task, split, status, count in rows:
        entry = splits.setdefault((challenge, task, split), {"challenge": challenge, "task": task, "split": split,
                                                             **{s: 0 for s in statuses}})
        entry[status] += count
    total = {s: sum(entry[s] for entry in splits.values()) for s in statuses}
    return {
        "evaluator_version": queueing.EVALUATOR_VERSION,
        "paused": bool(control and control.paused),
        "changed_at": as_utc(control.changed_at).isoformat() if control and control.changed_at else None,
        "changed_by": control.changed_by if control else None,
        "done": total["pending"] + total["queued"] + total["running"] == 0,
        "total": total,
        "splits": sorted(splits.values(), key=lambda e: (e["challenge"], e["task"], e["split"])),
    }


def history(db: Database, submission_id: int) -> list[dict]:
    """Every evaluation of a submission, newest first, with its GT and evaluator versions."""
    with db.read_session() as session:
        shown = session.scalar(select(Submission.current_evaluation_id).where(Submission.id == submission_id))
        rows = session.execute(
            select(Evaluation, GtVersion.content_hash, GtVersion.is_current)
            .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
            .where(Evaluation.submission_id == submission_id).order_by(Evaluation.id.desc())).all()
        return [{"evaluation_id": e.id, "status": e.status, "shown": e.id == shown, "rescore": e.is_rescore,
                 "evaluator_version": e.evaluator_version, "gt_version": content_hash[:12], "gt_current": is_current,
                 "error": e.error, "created_at": as_utc(e.created_at).isoformat() if e.created_at else None,
                 "finished_at": as_utc(e.finished_at).isoformat() if e.finished_at else None}
                for e, content_hash, is_current in rows]
