"""The outbox: queue messages are rows committed with the state they announce, published after
the commit, and re-published by a periodic sweep when publishing failed or a worker was lost.

sweep():
1. outbox rows unpublished for ``outbox_retry_seconds`` are published (broker was down);
2. running evaluations whose lease expired are set back to queued with a new outbox row
   (worker lost without the broker redelivering), or failed after ``MAX_ATTEMPTS`` claims;
3. queued evaluations whose newest message went out ``queued_republish_seconds`` ago and was
   never claimed get a new outbox row (the broker lost the message, e.g. Redis restarted
   without persistence);
4. with ``redeliver_queued`` (embedded workers: their in-memory queue dies with the process, and
   a stand-alone embedded worker polls the database this way) every queued evaluation is
   published again under its latest delivery id -- harmless, claims are idempotent.
"""

from __future__ import annotations

import logging
from datetime import timedelta
from typing import Protocol

from sqlalchemy import func, select

from ..db import Database
from ..models import Evaluation, OutboxMessage, utcnow
from ..settings import Settings
from .evaluation import MAX_ATTEMPTS, delivery_id, give_up

log = logging.getLogger(__name__)


class Dispatcher(Protocol):
    """Publishes one queue message type: "evaluate evaluation E" with a delivery id."""

    name: str

    def publish(self, evaluation_id: int, delivery: str) -> None: ...

    def ping(self) -> str: ...


def publish(db: Database, dispatcher: Dispatcher, message_ids: list[int]) -> int:
    """Publish the given outbox rows (after their commit); returns how many went out."""
    sent = 0
    for message_id in message_ids:
        with db.session() as session:
            message = session.get(OutboxMessage, message_id)
            if message is None or message.published_at is not None:
                continue
            message.attempts += 1
            try:
                dispatcher.publish(message.evaluation_id, delivery_id(message))
            except Exception as exc:  # noqa: BLE001 - broker down: the sweep retries
                log.warning("publishing outbox %s failed: %s", message_id, exc)
                message.last_error = f"{type(exc).__name__}: {exc}"
                continue
            message.published_at = utcnow()
            sent += 1
    return sent


def redeliver(db: Database, dispatcher: Dispatcher) -> int:
    """Publish every queued evaluation again under its latest outbox delivery id (no new rows)."""
    with db.read_session() as session:
        queued = session.execute(
            select(OutboxMessage.evaluation_id, func.max(OutboxMessage.id))
            .join(Evaluation, Evaluation.id == OutboxMessage.evaluation_id)
            .where(Evaluation.status == "queued").group_by(OutboxMessage.evaluation_id)
            .order_by(OutboxMessage.evaluation_id)).all()
    for evaluation_id, message_id in queued:
        dispatcher.publish(evaluation_id, f"outbox-{message_id}")
    return len(queued)


def sweep(db: Database, dispatcher: Dispatcher, settings: Settings, *, redeliver_queued: bool = False) -> dict:
    now = utcnow()
    requeued = gave_up = 0
    created: list[OutboxMessage] = []
    with db.session() as session:
        # Lost queued work is looked up before the stale running work is set back to queued: an
        # evaluation re-queued just now would otherwise count as lost too when its old message
        # is older than queued_republish_seconds, and get a second new message in the same sweep.
        lost_before = now - timedelta(seconds=settings.queued_republish_seconds)
        newest = (select(OutboxMessage.evaluation_id, func.max(OutboxMessage.id).label("message_id"))
                  .group_by(OutboxMessage.evaluation_id).subquery())
        lost = session.scalars(
            select(Evaluation).join(newest, newest.c.evaluation_id == Evaluation.id)
            .join(OutboxMessage, OutboxMessage.id == newest.c.message_id)
            .where(Evaluation.status == "queued", OutboxMessage.published_at < lost_before)).all()
        stale = session.scalars(select(Evaluation).where(
            Evaluation.status == "running", Evaluation.lease_expires_at < now)).all()
        for evaluation in stale:
            if evaluation.attempts >= MAX_ATTEMPTS:
                give_up(session, evaluation, now)
                gave_up += 1
            else:
                evaluation.status, evaluation.claimed_by, evaluation.lease_expires_at = "queued", None, None
                created.append(OutboxMessage(evaluation_id=evaluation.id, attempts=0))
                requeued += 1
        for evaluation in lost:
            created.append(OutboxMessage(evaluation_id=evaluation.id, attempts=0))
        republished = len(lost)
        session.add_all(created)
        session.flush()
        fresh = [message.id for message in created]
    cutoff = now - timedelta(seconds=settings.outbox_retry_seconds)
    with db.read_session() as session:
        overdue = session.scalars(select(OutboxMessage.id).where(
            OutboxMessage.published_at.is_(None), OutboxMessage.created_at < cutoff).order_by(OutboxMessage.id)).all()
    sent = publish(db, dispatcher, sorted(set(overdue) | set(fresh)))
    if redeliver_queued:
        sent += redeliver(db, dispatcher)
    return {"requeued": requeued, "gave_up": gave_up, "republished": republished, "published": sent}
