"""Noticing a claim nobody works on any more, within seconds instead of the full lease.

The lease (``running_lease_seconds``, 2000 s by default) is the last resort: it must exceed the
hard time limit, so a claim whose worker vanished would wait that long. Three faults leave such a
claim behind while the broker has nothing left to redeliver:

* the worker could not record its outcome (PostgreSQL down until its retries ran out) or was
  lost during such an outage;
* a chord's state in Redis was lost (Redis restarted without persistence): every chunk finished,
  but the merge step is never called;
* the broker restarted while a chord's chunks waited in it.

So a working claim proves it is alive: the worker writes ``heartbeat_at`` every
``HEARTBEAT_SECONDS`` while it computes or records, each chord chunk counts itself
(``chunks_done``) when it finishes, and a chord remembers the broker's ``run_id`` (Redis' id of
its server process, new after every restart). :func:`requeue_silent` (run by every sweep)
re-queues a running claim that is

1. a single task or a chord whose chunks all finished, silent for ``SILENT_AFTER_SECONDS``; or
2. a chord whose broker restarted since its launch (its chunks or its counter may be gone).

A chord's chunks waiting in the queue write nothing, so an unfinished chord is never re-queued
by silence alone; its messages are the broker's to redeliver. A re-queued claim's old worker, if
it was alive after all, finds its claim taken (chunks skip at once, outcomes are discarded).
"""

from __future__ import annotations

import logging
import threading
from contextlib import contextmanager
from datetime import timedelta

from sqlalchemy import and_, or_, select, update

from ...db import Database
from ...models import Evaluation, OutboxMessage, utcnow

log = logging.getLogger(__name__)

HEARTBEAT_SECONDS = 5.0
SILENT_AFTER_SECONDS = 30.0  # six missed heartbeats


def _claimed(evaluation_id: int, delivery: str):
    return and_(Evaluation.id == evaluation_id, Evaluation.status == "running", Evaluation.claimed_by == delivery)


def beat(db: Database, evaluation_id: int, delivery: str) -> bool:
    """Record that this delivery still works on its claim; False when the claim is gone."""
    with db.session() as session:
        return session.execute(update(Evaluation).where(_claimed(evaluation_id, delivery))
                               .values(heartbeat_at=utcnow())).rowcount == 1


@contextmanager
def heartbeat(db: Database, plan, interval: float = HEARTBEAT_SECONDS):
    """Beat for ``plan``'s claim from a thread while the body runs (the body may hold the GIL in
    numpy or numba code only briefly; a failed beat -- PostgreSQL down -- is just missed)."""
    stop = threading.Event()

    def run() -> None:
        while not stop.wait(interval):
            try:
                beat(db, plan.evaluation_id, plan.delivery_id)
            except Exception as exc:  # noqa: BLE001 - the claim falls silent and is re-queued
                log.warning("heartbeat of evaluation %s failed: %s", plan.evaluation_id, exc)

    thread = threading.Thread(target=run, name=f"heartbeat-{plan.evaluation_id}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(interval)


def chord_started(db: Database, plan, chunks: int, broker_run_id: str | None) -> bool:
    """Before a chord is published: how many chunks must report, and on which broker run."""
    with db.session() as session:
        return session.execute(update(Evaluation).where(_claimed(plan.evaluation_id, plan.delivery_id))
                               .values(chunks_total=chunks, chunks_done=0, broker_run_id=broker_run_id,
                                       heartbeat_at=utcnow())).rowcount == 1


def chunk_finished(db: Database, evaluation_id: int, delivery: str, *, all_done: bool = False) -> bool:
    """Count one finished chunk (``all_done``: the merge step runs, so every chunk reported)."""
    done = Evaluation.chunks_total if all_done else Evaluation.chunks_done + 1
    with db.session() as session:
        return session.execute(update(Evaluation).where(_claimed(evaluation_id, delivery))
                               .values(chunks_done=done, heartbeat_at=utcnow())).rowcount == 1


def requeue_silent(db: Database, broker_run_id: str | None = None, *,
                   silent_after: float = SILENT_AFTER_SECONDS) -> tuple[list[int], int]:
    """Re-queue (or give up on) the claims described above; returns the new outbox message ids
    (for the caller to publish) and how many claims gave up."""
    from .claims import MAX_ATTEMPTS, give_up

    now = utcnow()
    silent = Evaluation.heartbeat_at < now - timedelta(seconds=silent_after)
    nothing_outstanding = or_(Evaluation.chunks_total.is_(None), Evaluation.chunks_done >= Evaluation.chunks_total)
    lost = silent & nothing_outstanding
    if broker_run_id is not None:
        lost = lost | (Evaluation.chunks_total.is_not(None) & Evaluation.broker_run_id.is_not(None)
                       & (Evaluation.broker_run_id != broker_run_id))
    messages: list[OutboxMessage] = []
    gave_up = 0
    with db.session() as session:
        candidates = session.execute(select(Evaluation.id, Evaluation.claimed_by, Evaluation.heartbeat_at)
                                     .where(Evaluation.status == "running", lost)).all()
        for evaluation_id, delivery, seen in candidates:
            # Only if nothing moved since we looked: a late heartbeat keeps the claim.
            unchanged = and_(_claimed(evaluation_id, delivery), Evaluation.heartbeat_at == seen)
            evaluation = session.scalar(select(Evaluation).where(unchanged).with_for_update())
            if evaluation is None:
                continue
            log.warning("evaluation %s: claim %s fell silent (worker lost, outcome not recorded, or chord lost); "
                        "re-queued", evaluation_id, delivery)
            if evaluation.attempts >= MAX_ATTEMPTS:
                give_up(session, evaluation, now)
                gave_up += 1
                continue
            evaluation.status, evaluation.claimed_by, evaluation.lease_expires_at = "queued", None, None
            messages.append(OutboxMessage(evaluation_id=evaluation_id, attempts=0))
        session.add_all(messages)
        session.flush()
        return [message.id for message in messages], gave_up
