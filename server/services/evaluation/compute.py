"""Computing a claimed evaluation with the evaluator library: whole, or as a chord's chunks.

Large submissions are split into chunks of sequences; each chunk reduces to the evaluator's
mergeable :class:`SequenceStats` (``sequence_stats`` per sequence, ``merge_stats`` per chunk) and
the reduce step merges the chunks in sequence-name order and calls ``finalize`` -- the same
per-sequence statistics the single-process ``evaluate`` is built from. The 3D tasks are always
one task: ``evaluate_body3d`` / ``evaluate_hand3d`` (see ``tasks3d``).
"""

from __future__ import annotations

import logging

from evaluator.errors import InvalidInput

from ...db import Database
from ...settings import Settings
from .. import tasks3d
from .cache import COLLECTIONS
from .claims import Plan, claim, record_failure, record_success
from .liveness import heartbeat

log = logging.getLogger(__name__)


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
    with heartbeat(db, plan):
        try:
            results = evaluate_whole(plan)
        except Exception as exc:
            log.exception("evaluation %s failed", evaluation_id)
            record_failure(db, plan, failure_message(exc))
            return "failed"
        return "finished" if record_success(db, plan, results) else "discarded"
