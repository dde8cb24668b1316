"""Claiming an evaluation for one delivery and recording its outcome exactly once.

A delivery claims with one conditional UPDATE (queued -> running, or a redelivery of the same
message, or a running claim whose lease expired); the outcome is written by another conditional
UPDATE (running and still claimed by this delivery -> finished/failed, :func:`_close_claim`) in
the same transaction as the result rows, so duplicate or late deliveries compute at most in vain
and never write twice.

While a claim computes, its worker writes ``heartbeat_at`` (:mod:`.liveness`); a claim that falls
silent is re-queued long before its lease expires.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import orjson
from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session

from ... import filestore
from ...db import Database
from ...models import TERMINAL_STATUSES, Evaluation, GtVersion, ResultRow, Split, Submission, Task, utcnow
from ...settings import Settings
from .queueing import bump_leaderboard
from .rows import flatten_results

MAX_ATTEMPTS = 3


@dataclass(frozen=True)
class Plan:
    """Everything a worker needs to compute one claimed evaluation."""

    evaluation_id: int
    submission_id: int
    delivery_id: str
    gt_dir: Path
    pred_dir: Path
    protocol: str
    task: str
    num_sequences: int
    gt_key: str = ""  # the folders' file-store keys: a chord chunk on another machine fetches them
    pred_key: str = ""


def claim(db: Database, settings: Settings, evaluation_id: int, delivery: str) -> Plan | None:
    """Atomically mark the evaluation running for this delivery; ``None`` when someone else owns
    it or it is already terminal."""
    now = utcnow()
    with db.session() as session:
        claimed = session.execute(
            update(Evaluation)
            .where(
                Evaluation.id == evaluation_id,
                Evaluation.attempts < MAX_ATTEMPTS,  # e.g. killed by the hard time limit each time
                or_(
                    Evaluation.status == "queued",
                    (Evaluation.status == "running") & (Evaluation.claimed_by == delivery),
                    (Evaluation.status == "running") & (Evaluation.lease_expires_at < now),
                ),
            )
            .values(status="running", claimed_by=delivery, attempts=Evaluation.attempts + 1, started_at=now,
                    heartbeat_at=now, chunks_total=None, chunks_done=0, broker_run_id=None,
                    lease_expires_at=now + timedelta(seconds=settings.running_lease_seconds))
        ).rowcount
        if claimed != 1:
            _give_up_if_exhausted(session, evaluation_id, now)
            return None
        row = session.execute(
            select(Evaluation.submission_id, GtVersion.storage_dir, GtVersion.protocol, Task.kind,
                   Submission.upload_dir, Submission.num_sequences)
            .join(Submission, Submission.id == Evaluation.submission_id)
            .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
            .join(Split, Split.id == Submission.split_id)
            .join(Task, Task.id == Split.task_id)
            .where(Evaluation.id == evaluation_id)
        ).one()
        session.execute(update(Submission).where(Submission.id == row[0], Submission.status == "queued")
                        .values(status="running", updated_at=now))
    # Fetched from the file store when this machine has no copy yet. Should the store be down,
    # the error leaves the claim without heartbeats: the sweeper re-queues it (liveness).
    store = filestore.store_for(settings)
    return Plan(evaluation_id, row[0], delivery, store.local_folder(row[1]), store.local_folder(row[4]),
                row[2], row[3], row[5], gt_key=row[1], pred_key=row[4])


def _give_up_if_exhausted(session: Session, evaluation_id: int, now) -> None:
    evaluation = session.get(Evaluation, evaluation_id)
    if evaluation is not None and evaluation.status not in TERMINAL_STATUSES and evaluation.attempts >= MAX_ATTEMPTS:
        give_up(session, evaluation, now)


def give_up(session: Session, evaluation: Evaluation, now) -> None:
    """Fail an evaluation that was claimed MAX_ATTEMPTS times without finishing."""
    evaluation.status, evaluation.finished_at, evaluation.lease_expires_at = "failed", now, None
    evaluation.error = f"gave up after {evaluation.attempts} attempts (worker lost or timed out)"
    session.execute(update(Submission).where(Submission.id == evaluation.submission_id,
                                             Submission.current_evaluation_id.is_(None))
                    .values(status="failed", error=evaluation.error, updated_at=now))


def _close_claim(session: Session, plan: Plan, **values) -> bool:
    """The one "still claimed by this delivery" UPDATE: running + claimed_by -> ``values``."""
    return session.execute(
        update(Evaluation)
        .where(Evaluation.id == plan.evaluation_id, Evaluation.status == "running",
               Evaluation.claimed_by == plan.delivery_id)
        .values(finished_at=utcnow(), lease_expires_at=None, **values)
    ).rowcount == 1


def record_success(db: Database, plan: Plan, results: dict) -> bool:
    """Store the results once; False when the claim was lost (cancelled, taken over, done)."""
    with db.session() as session:
        if not _close_claim(session, plan, status="finished", error=None,
                            results_json=orjson.dumps(results, option=orjson.OPT_SERIALIZE_NUMPY).decode()):
            return False
        session.add_all(ResultRow(evaluation_id=plan.evaluation_id, metric=m, joint=j, value=v)
                        for m, j, v in flatten_results(results, plan.task))
        submission = session.get(Submission, plan.submission_id)
        submission.status, submission.error = "finished", None
        submission.current_evaluation_id = plan.evaluation_id  # a rescore replaces the row shown only now
        submission.updated_at = utcnow()
        bump_leaderboard(session, submission.split_id)
    return True


def record_failure(db: Database, plan: Plan, message: str) -> bool:
    with db.session() as session:
        if not _close_claim(session, plan, status="failed", error=message):
            return False
        submission = session.get(Submission, plan.submission_id)
        if submission.current_evaluation_id is None:  # a failed rescore keeps the old result
            submission.status, submission.error, submission.updated_at = "failed", message, utcnow()
    return True


def record_timeout(db: Database, evaluation_id: int, delivery: str, message: str) -> bool:
    """Fail a claimed evaluation whose worker process was killed at the hard time limit (called
    by the worker's main process: the killed child cannot record anything, and Celery
    acknowledges the message, so it is never redelivered)."""
    with db.read_session() as session:
        submission_id = session.scalar(select(Evaluation.submission_id).where(Evaluation.id == evaluation_id))
    if submission_id is None:
        return False
    return record_failure(db, Plan(evaluation_id, submission_id, delivery, Path(), Path(), "", "", 0), message)
