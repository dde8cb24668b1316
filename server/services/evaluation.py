"""Evaluating a submission: claim, compute with the evaluator library, record exactly once.

Idempotency: an :class:`Evaluation` is unique on (submission, GT version, evaluator version).
A delivery claims it with one conditional UPDATE (queued -> running, or a redelivery of the same
message, or a running claim whose lease expired); results are written by another conditional
UPDATE (running and still claimed by this delivery -> finished) in the same transaction as the
result rows, so duplicate or late deliveries compute at most in vain and never write twice.

Large submissions are split into chunks of sequences; each chunk reduces to the evaluator's
mergeable :class:`SequenceStats` (``sequence_stats`` per sequence, ``merge_stats`` per chunk) and
the reduce step merges the chunks in sequence-name order and calls ``finalize`` -- the same
per-sequence statistics the single-process ``evaluate`` is built from. The 3D tasks are always
one task: ``evaluate_body3d`` / ``evaluate_hand3d`` (see ``tasks3d``).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import orjson
from sqlalchemy import event, or_, select, update
from sqlalchemy.orm import Session

import evaluator
from evaluator.errors import InvalidInput

from ..db import Database
from ..models import (
    Evaluation,
    GtVersion,
    OutboxMessage,
    ResultRow,
    Split,
    Submission,
    Task,
    utcnow,
)
from ..settings import Settings
from . import tasks3d
from .errors import Conflict, NotFound

log = logging.getLogger(__name__)

EVALUATOR_VERSION = evaluator.__version__
TERMINAL = ("finished", "failed", "cancelled")
MAX_ATTEMPTS = 3


class CollectionCache:
    """A small thread-safe LRU of parsed collections keyed by folder. GT folders are content
    addressed and submission folders are written once, so entries never go stale."""

    def __init__(self, size: int = 4):
        self.size = size
        self._items: OrderedDict[str, object] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, folder: Path, role: str):
        from evaluator.formats import load_collection

        key = f"{role}:{Path(folder).resolve()}"
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        collection, report = load_collection(Path(folder), role=role)
        report.raise_if_errors()
        self.put(folder, role, collection)
        return collection

    def put(self, folder: Path, role: str, collection) -> None:
        key = f"{role}:{Path(folder).resolve()}"
        with self._lock:
            self._items[key] = collection
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


COLLECTIONS = CollectionCache()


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


# --- queueing ---------------------------------------------------------------------------------

def enqueue(session: Session, submission: Submission, gt: GtVersion, *, force: bool = False) -> OutboxMessage | None:
    """Get or create the evaluation of ``submission`` on ``gt`` and add its outbox message.

    Returns ``None`` (nothing to do) when that evaluation already finished and ``force`` is off.
    The caller commits; the message is published only after that commit.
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
        # A forced re-run or a retry after failure/cancellation: start over, results included.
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
    from .leaderboard import local_change_committed

    session.execute(update(Split).where(Split.id == split_id).values(leaderboard_version=Split.leaderboard_version + 1))
    event.listen(session, "after_commit", local_change_committed, once=True)


# --- claiming and recording -------------------------------------------------------------------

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
    return Plan(evaluation_id, row[0], delivery, settings.data_dir / row[1], settings.data_dir / row[4],
                row[2], row[3], row[5])


def _give_up_if_exhausted(session: Session, evaluation_id: int, now) -> None:
    evaluation = session.get(Evaluation, evaluation_id)
    if evaluation is not None and evaluation.status not in TERMINAL and evaluation.attempts >= MAX_ATTEMPTS:
        give_up(session, evaluation, now)


def give_up(session: Session, evaluation: Evaluation, now) -> None:
    """Fail an evaluation that was claimed MAX_ATTEMPTS times without finishing."""
    evaluation.status, evaluation.finished_at, evaluation.lease_expires_at = "failed", now, None
    evaluation.error = f"gave up after {evaluation.attempts} attempts (worker lost or timed out)"
    session.execute(update(Submission).where(Submission.id == evaluation.submission_id,
                                             Submission.current_evaluation_id.is_(None))
                    .values(status="failed", error=evaluation.error, updated_at=now))


def record_success(db: Database, plan: Plan, results: dict) -> bool:
    """Store the results once; False when the claim was lost (cancelled, taken over, done)."""
    now = utcnow()
    with db.session() as session:
        done = session.execute(
            update(Evaluation)
            .where(Evaluation.id == plan.evaluation_id, Evaluation.status == "running",
                   Evaluation.claimed_by == plan.delivery_id)
            .values(status="finished", finished_at=now, lease_expires_at=None, error=None,
                    results_json=orjson.dumps(results, option=orjson.OPT_SERIALIZE_NUMPY).decode())
        ).rowcount
        if done != 1:
            return False
        session.add_all(ResultRow(evaluation_id=plan.evaluation_id, metric=m, joint=j, value=v)
                        for m, j, v in flatten_results(results, plan.task))
        submission = session.get(Submission, plan.submission_id)
        submission.status, submission.error = "finished", None
        submission.current_evaluation_id = plan.evaluation_id
        submission.updated_at = now
        bump_leaderboard(session, submission.split_id)
    return True


def record_failure(db: Database, plan: Plan, message: str) -> bool:
    now = utcnow()
    with db.session() as session:
        done = session.execute(
            update(Evaluation)
            .where(Evaluation.id == plan.evaluation_id, Evaluation.status == "running",
                   Evaluation.claimed_by == plan.delivery_id)
            .values(status="failed", finished_at=now, lease_expires_at=None, error=message)
        ).rowcount
        if done != 1:
            return False
        submission = session.get(Submission, plan.submission_id)
        if submission.current_evaluation_id is None:  # a failed rescore keeps the old result
            submission.status, submission.error, submission.updated_at = "failed", message, now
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


# --- computing ----------------------------------------------------------------------------------

def _collections(plan: Plan):
    return COLLECTIONS.get(plan.gt_dir, "gt"), COLLECTIONS.get(plan.pred_dir, "pred")


def evaluate_whole(plan: Plan) -> dict:
    """Single-process evaluation: exactly what ``posetrack-eval`` (``evaluate``, or ``pose3d`` /
    ``hand3d`` for the 3D tasks) computes on the same files."""
    from evaluator.evaluate import evaluate

    if tasks3d.is_3d(plan.task):
        return tasks3d.evaluate(plan.task, plan.gt_dir, plan.pred_dir)
    gt, pred = _collections(plan)
    return evaluate(gt, pred, protocol=plan.protocol, tasks=(plan.task,), per_sequence=True)


def chunks_of(plan: Plan, settings: Settings) -> list[list[str]] | None:
    """Sequence-name chunks for a chord, or ``None`` when the submission is small or of a 3D task
    (the 3D evaluator has no per-sequence statistics to merge: always one task)."""
    if tasks3d.is_3d(plan.task) or plan.num_sequences < settings.chord_min_sequences:
        return None
    names = sorted(COLLECTIONS.get(plan.gt_dir, "gt"))
    size = max(1, settings.chord_chunk_sequences)
    return [names[i:i + size] for i in range(0, len(names), size)]


def _chunk_predictions(plan: Plan, names: list[str]) -> dict:
    """Only the chunk's prediction files are parsed (each chord worker reads its share); uploads
    whose files are not named after their sequences fall back to the whole (cached) collection."""
    from evaluator.formats import load_collection

    files = [plan.pred_dir / f"{name}.json" for name in names]
    if not all(path.is_file() for path in files):
        return COLLECTIONS.get(plan.pred_dir, "pred")
    pred = {}
    for name, path in zip(names, files):
        part, _report = load_collection(path, role="pred")  # validated at upload
        if name not in part:
            return COLLECTIONS.get(plan.pred_dir, "pred")
        pred[name] = part[name]
    return pred


def evaluate_chunk(plan: Plan, names: list[str]) -> bytes:
    """Map step: merged statistics of the given sequences, serialised."""
    from evaluator.evaluate import batch_stats

    gt = COLLECTIONS.get(plan.gt_dir, "gt")
    pred = _chunk_predictions(plan, names)
    # One batch: the tracking state machine advances all sequences of the chunk together.
    pairs = [(gt[name], pred.get(name)) for name in names]
    return batch_stats(pairs, protocol=plan.protocol, tasks=(plan.task,)).to_bytes()


def finish_chunks(plan: Plan, blobs: list[bytes]) -> dict:
    """Reduce step: merge the chunk statistics (in chunk = sequence-name order) and finalize."""
    from evaluator.evaluate import SequenceStats, finalize, merge_stats

    return finalize(merge_stats([SequenceStats.from_bytes(blob) for blob in blobs]), per_sequence=True)


def failure_message(exc: BaseException) -> str:
    # celery's SoftTimeLimitExceeded, not imported here (embedded has none). It may arrive wrapped:
    # raised inside a module's import, it surfaces as "ImportError: initialization failed".
    cause: BaseException | None = exc
    while cause is not None:
        if type(cause).__name__ == "SoftTimeLimitExceeded":
            return "evaluation exceeded the soft time limit"
        cause = cause.__cause__ or cause.__context__
    if isinstance(exc, InvalidInput):
        return f"invalid input: {exc}"
    return f"evaluation error: {type(exc).__name__}: {exc}"


def run_in_process(db: Database, settings: Settings, evaluation_id: int, delivery: str) -> str:
    """Claim and evaluate in this process (embedded worker) in one pass: chunks would only add
    work here, and the predictions parsed during validation are reused from the cache."""
    plan = claim(db, settings, evaluation_id, delivery)
    if plan is None:
        return "skipped"
    try:
        results = evaluate_whole(plan)
    except Exception as exc:
        log.exception("evaluation %s failed", evaluation_id)
        record_failure(db, plan, failure_message(exc))
        return "failed"
    return "finished" if record_success(db, plan, results) else "discarded"


# --- results as rows ------------------------------------------------------------------------------

def _joint_names(task: str | None, results: dict) -> set[str]:
    from evaluator.joints import JOINT_NAMES

    if task is not None and tasks3d.is_3d(task):
        return set(tasks3d.joint_names(task, results)) | {"total"}
    return set(JOINT_NAMES) | {"total"}


def flatten_results(results: dict, task: str | None = None) -> list[tuple[str, str, float | None]]:
    """(metric, joint, value) rows of the numeric leaves:
    ``{"pose_estimation": {"ap": {"nose": 70.1, "total": 75.0}}}`` gives ("pose_estimation.ap",
    "nose", 70.1) and ("pose_estimation.ap", "total", 75.0); ``{"counts": {"nose": {"misses": 3}}}``
    gives ("...counts.misses", "nose", 3); a leaf outside any joint gets joint "total".
    ``per_sequence`` and non-numeric leaves stay in the JSON only.

    3D results (``task`` body-3d / hand-3d) have their metrics at the top level and the task's
    joints (the skeleton's, or the 21 hand keypoints): ``{"mpjpe": {"pelvis": 12.0, "total": 40.1}}``
    gives ("mpjpe", "pelvis", 12.0), ``{"epe3d_mean": {"root_relative": {"total": 9.1}}}`` gives
    ("epe3d_mean.root_relative", "total", 9.1), and the top-level counts (``num_poses``) become
    (key, "total") rows."""
    joints = _joint_names(task, results)
    rows: list[tuple[str, str, float | None]] = []

    def number(value) -> float | None:
        if value is None:
            return None
        value = float(value)
        return None if value != value else value  # NaN is stored as NULL

    def walk(prefix: str, node: dict, joint: str | None) -> None:
        for key, value in node.items():
            numeric = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
            if joint is None and key in joints:
                if isinstance(value, dict):
                    walk(prefix, value, key)
                elif numeric:
                    rows.append((prefix, key, number(value)))
            elif isinstance(value, dict):
                walk(f"{prefix}.{key}", value, joint)
            elif numeric:
                rows.append((f"{prefix}.{key}", joint or "total", number(value)))

    is_3d = task is not None and tasks3d.is_3d(task)
    for section, node in results.items():
        if section != "per_sequence" and isinstance(node, dict):
            walk(section, node, None)
        elif is_3d and isinstance(node, (int, float)) and not isinstance(node, bool):
            rows.append((section, "total", number(node)))
    return rows


# --- admin operations -------------------------------------------------------------------------------

MAX_ROW_ID = 2**31 - 1  # INTEGER primary keys (PostgreSQL int4; SQLite takes up to 2**63 - 1)


def get_submission(session: Session, submission_id: int) -> Submission | None:
    """The submission, or None -- also for ids no row can have (a bare lookup of such an id
    raises in the database driver, which would surface as a 500)."""
    if not 0 < submission_id <= MAX_ROW_ID:
        return None
    return session.get(Submission, submission_id)


def reevaluate(session: Session, submission_id: int, *, force: bool = False) -> OutboxMessage | None:
    from .catalog import current_gt

    submission = get_submission(session, submission_id)
    if submission is None:
        raise NotFound(f"no submission {submission_id}")
    if submission.status == "cancelled" and not force:
        raise Conflict("submission is cancelled; use force to evaluate it anyway")
    return enqueue(session, submission, current_gt(session, submission.split_id), force=force)
