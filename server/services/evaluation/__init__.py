"""Evaluating a submission: queue, claim, compute with the evaluator library, record exactly once.

Idempotency: an :class:`Evaluation` is unique on (submission, GT version, evaluator version).
The modules, one job each:

- :mod:`.cache` -- parsed collections kept between evaluations;
- :mod:`.queueing` -- get or create an evaluation and its outbox message;
- :mod:`.claims` -- the claim / record protocol (at most one outcome per evaluation);
- :mod:`.liveness` -- heartbeats, chord progress, re-queueing claims that fell silent;
- :mod:`.compute` -- the evaluator's work, whole or in chord chunks;
- :mod:`.rows` -- results as (metric, joint, value) rows;
- :mod:`.lookups` -- admin look-ups and manual re-evaluation;
- :mod:`.rescore` -- rescoring every finished submission after a GT or evaluator change.

This package re-exports the names its callers use (``evaluation.claim`` etc.).
"""

from .cache import COLLECTIONS, CollectionCache
from .claims import MAX_ATTEMPTS, Plan, claim, give_up, record_failure, record_success, record_timeout
from .compute import chunks_of, evaluate_chunk, evaluate_whole, failure_message, finish_chunks, run_in_process
from .lookups import MAX_ROW_ID, get_submission, reevaluate
from .queueing import EVALUATOR_VERSION, bump_leaderboard, delivery_id, enqueue
from .rows import flatten_results

__all__ = [
    "COLLECTIONS",
    "EVALUATOR_VERSION",
    "MAX_ATTEMPTS",
    "MAX_ROW_ID",
    "CollectionCache",
    "Plan",
    "bump_leaderboard",
    "chunks_of",
    "claim",
    "delivery_id",
    "enqueue",
    "evaluate_chunk",
    "evaluate_whole",
    "failure_message",
    "finish_chunks",
    "flatten_results",
    "get_submission",
    "give_up",
    "record_failure",
    "record_success",
    "record_timeout",
    "reevaluate",
    "run_in_process",
]
