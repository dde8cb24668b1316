"""The Celery app and its tasks (``celery -A server.worker.celery_app worker``).

Delivery guarantees: ``acks_late`` + ``task_reject_on_worker_lost`` (a message is acknowledged only
after its task returned, and requeued when the worker process dies), prefetch 1 (a busy worker
holds no backlog), soft/hard time limits, and a Redis visibility timeout above the hard limit
(otherwise Redis would hand a still-running message to a second worker). Tasks are idempotent:
the claim/record protocol in ``server.services.evaluation`` makes redeliveries harmless.

One message type per job: ``server.evaluate(evaluation_id)``. Large submissions fan out into a
chord ``server.evaluate_chunk`` x N -> ``server.merge_chunks``; ``server.sweep`` runs periodically
(beat) to publish outbox rows and re-queue stale work.
"""

from __future__ import annotations

import base64
import importlib
import logging

from celery import Celery, chord
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_init, worker_process_init, worker_ready
from celery.worker.request import Request
from sqlalchemy.exc import OperationalError

from ..db import Database
from ..services import board_store, evaluation, outbox
from ..services.evaluation import liveness, rescore
from ..settings import Settings, get_settings
from .broker_probe import BrokerProbe

log = logging.getLogger(__name__)


def make_celery(settings: Settings) -> Celery:
    app = Celery("posetrack", broker=settings.broker_url, backend=settings.resolved_result_backend)
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_soft_time_limit=settings.task_soft_time_limit or None,  # 0: no soft limit
        task_time_limit=settings.task_hard_time_limit,
        # A killed worker's unacknowledged message becomes visible again after the visibility
        # timeout; workers scan for such messages every restore interval (no throttling). A scan
        # holds a Redis lock: kombu's default lock expiry (300 s) kept every worker from restoring
        # anything for 5 minutes after one was SIGKILLed mid-scan. A scan takes milliseconds, and
        # two overlapping scans restore each message once (each restore is a WATCH transaction).
        # Bounded socket waits: a frozen Redis accepts connections (the kernel does) but never
        # answers, and without a timeout a publish waits as long as it stays frozen.
        broker_transport_options={"visibility_timeout": settings.broker_visibility_timeout,
                                  "unacked_restore_interval": settings.broker_restore_interval_seconds,
                                  "unacked_restore_throttle": 1,
                                  "unacked_mutex_expire": 10,
                                  "socket_timeout": settings.broker_socket_timeout,
                                  "socket_connect_timeout": settings.broker_connect_timeout},
        broker_connection_timeout=settings.broker_connect_timeout,
        result_backend_transport_options={"visibility_timeout": settings.broker_visibility_timeout},
        redis_socket_timeout=settings.broker_socket_timeout,
        redis_socket_connect_timeout=settings.broker_connect_timeout,
        result_expires=24 * 3600,
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        broker_connection_retry_on_startup=True,
        task_default_queue="posetrack",
        beat_schedule={"sweep": {"task": "server.sweep", "schedule": settings.sweep_interval_seconds}},
        worker_hijack_root_logger=False,
    )
    return app


settings = get_settings()
app = make_celery(settings)
_db: Database | None = None
_boards = None  # this process's LeaderboardCache writing to the shared store (None: no store)


@worker_init.connect
def _lower_priority(**_kwargs) -> None:
    # In the main process, before the pool forks: every worker process inherits it.
    if settings.worker_nice:
        import os

        os.nice(settings.worker_nice)


@worker_process_init.connect
def _fresh_connections(**_kwargs) -> None:
    # Connections must not be shared across fork (nor the file store's boto3 clients).
    global _db, _boards
    _db = _boards = None
    from .. import filestore

    filestore.forget_stores()


def _precompute_boards(submission_id: int) -> None:
    """Render the split's boards into the shared store right after a result was recorded."""
    global _boards
    try:
        if _boards is None:
            from ..services.leaderboard import LeaderboardCache

            shared = board_store.from_settings(settings)
            if shared is None:
                return
            _boards = LeaderboardCache(settings.leaderboard_cache_seconds, settings.leaderboard_stale_seconds, shared)
        board_store.precompute(_boards, database(), submission_id)
    except Exception:
        log.exception("precomputing the boards of submission %s failed", submission_id)


# What evaluation tasks import lazily (the evaluator's entry points and their deferred imports).
_TASK_MODULES = ("evaluator.evaluate", "evaluator.formats", "evaluator.metrics.bootstrap", "evaluator.pose3d.evaluate",
                 "evaluator.results", "evaluator.validation", "scipy.sparse")


@worker_process_init.connect
def _import_the_evaluator(**_kwargs) -> None:
    # Import what tasks use before the first task starts: otherwise its time limits include the
    # imports (slow in a fresh checkout without bytecode caches), and a soft limit landing inside
    # one is reported as an ImportError.
    for name in _TASK_MODULES:
        importlib.import_module(name)


@worker_ready.connect
def _rescore_on_start(**_kwargs) -> None:
    # A worker with a newer evaluator than the one behind finished results starts their rescore.
    try:
        planned = rescore.plan_all(database())
        log.info("rescore: %d submission(s) planned at start; %d queued", planned, rescore.feed(database(),
                                                                                             CeleryDispatcher()))
    except Exception:
        log.exception("planning the rescore at start failed")


def _feed_rescore() -> None:
    """After each job: the next rescore goes out if no upload waits (rescore.feed)."""
    try:
        rescore.feed(database(), CeleryDispatcher())
    except Exception:
        log.exception("feeding the rescore failed")


def database() -> Database:
    global _db
    if _db is None:
        _db = Database(settings.resolved_database_url)
    return _db


class CeleryDispatcher:
    """Publishes ``server.evaluate`` with the outbox delivery id as the task id."""

    name = "celery"

    def __init__(self, celery: Celery | None = None):
        self.celery = celery or app
        self._probe: BrokerProbe | None = None

    def publish(self, evaluation_id: int, delivery: str) -> None:
        # ignore_result: the outcome is recorded in the database; without it every publish also
        # subscribes on the result backend (Celery's ~19 s reconnect when Redis is down).
        self.celery.send_task("server.evaluate", args=[evaluation_id], task_id=delivery, ignore_result=True,
                              retry=True, retry_policy={"max_retries": 2, "interval_start": 0.2,
                                                        "interval_step": 0.5, "interval_max": 1.0})

    def ping(self) -> str:
        # The last outcome of a background ping: /health never waits on a frozen broker.
        if self._probe is None:
            self._probe = BrokerProbe(self._ping_now)
        return self._probe.status()

    def _ping_now(self) -> None:
        import redis

        # This dispatcher's broker, not the module's (an app may be made for other settings).
        redis.Redis.from_url(self.celery.conf.broker_url, socket_timeout=1, socket_connect_timeout=1).ping()

    def broker_run_id(self) -> str | None:
        """Redis' id of its server process (new after every restart); None when unreachable."""
        import redis

        try:
            client = redis.Redis.from_url(self.celery.conf.broker_url, socket_timeout=1, socket_connect_timeout=1)
            return str(client.info("server")["run_id"])
        except Exception as exc:  # noqa: BLE001 - no restart is detected while the broker is down
            log.warning("broker run id unavailable: %s", exc)
            return None


def _plan_args(plan: evaluation.Plan) -> dict:
    return {"evaluation_id": plan.evaluation_id, "submission_id": plan.submission_id,
            "delivery_id": plan.delivery_id, "gt_dir": str(plan.gt_dir), "pred_dir": str(plan.pred_dir),
            "protocol": plan.protocol, "task": plan.task, "num_sequences": plan.num_sequences,
            "gt_key": plan.gt_key, "pred_key": plan.pred_key}


def _plan(args: dict, *, fetch: bool = True) -> evaluation.Plan:
    """The plan of a chord step, with this machine's local copies of its folders (the claiming
    worker may have run elsewhere; ``gt_key`` / ``pred_key`` are absent in messages of older
    workers, whose paths are then used as they are). The merge step reads no files: no fetch."""
    from pathlib import Path

    from .. import filestore

    plan = {**args, "gt_dir": Path(args["gt_dir"]), "pred_dir": Path(args["pred_dir"])}
    store = filestore.store_for(settings)
    for key, folder in (("gt_key", "gt_dir"), ("pred_key", "pred_dir")):
        if fetch and args.get(key):
            plan[folder] = store.local_folder(args[key])
    return evaluation.Plan(**plan)


class EvaluateRequest(Request):
    """A hard time limit fails the evaluation at once, with a message: Celery acknowledges a
    timed-out message (no redelivery) and the killed child process cannot record anything, so
    without this the submission would stay ``running`` until its lease expired."""

    def on_timeout(self, soft, timeout):
        super().on_timeout(soft, timeout)
        if not soft:
            try:
                evaluation.record_timeout(database(), int(self.args[0]), self.id,
                                          f"evaluation exceeded the hard time limit of {timeout:g} s")
            except Exception:
                log.exception("recording the time-out of %s failed", self.id)


@app.task(name="server.evaluate", bind=True, autoretry_for=(OperationalError,), retry_backoff=True, max_retries=5,
          Request=EvaluateRequest)
def evaluate_task(self, evaluation_id: int) -> str:
    plan = evaluation.claim(database(), settings, evaluation_id, self.request.id)
    if plan is None:
        return "skipped"
    with liveness.heartbeat(database(), plan):
        try:
            chunks = evaluation.chunks_of(plan, settings)
            if chunks is not None:
                # Counted before the chord exists, so a lost chord is recognised (liveness).
                if not liveness.chord_started(database(), plan, len(chunks), CeleryDispatcher().broker_run_id()):
                    return "discarded"
                args = _plan_args(plan)
                chord(evaluate_chunk_task.s(args, names) for names in chunks)(merge_chunks_task.s(args))
                return f"chord of {len(chunks)} chunks"
            results = evaluation.evaluate_whole(plan)
        except OperationalError:
            raise
        except (Exception, SoftTimeLimitExceeded) as exc:
            log.exception("evaluation %s failed", evaluation_id)
            return _failed(plan, evaluation.failure_message(exc))
        finished = evaluation.record_success(database(), plan, results)
    return _recorded(plan, finished)


def _failed(plan: evaluation.Plan, message: str) -> str:
    evaluation.record_failure(database(), plan, message)
    _feed_rescore()
    return "failed"


def _recorded(plan: evaluation.Plan, finished: bool) -> str:
    """After ``record_success``: the board bodies of a finished result, then the next rescore."""
    if finished:
        _precompute_boards(plan.submission_id)
    _feed_rescore()
    return "finished" if finished else "discarded"


class ChunkRequest(Request):
    """A chunk killed at the hard time limit fails its evaluation at once. Its chord then never
    calls ``merge_chunks`` (a header task that died has no value to pass on), so without this the
    evaluation would stay ``running`` until the sweeper found its lease expired. The claim is the
    parent's delivery id, carried in the chunk's plan arguments."""

    def on_timeout(self, soft, timeout):
        super().on_timeout(soft, timeout)
        if not soft:
            try:
                args = self.args[0]
                evaluation.record_timeout(database(), int(args["evaluation_id"]), args["delivery_id"],
                                          f"an evaluation chunk exceeded the hard time limit of {timeout:g} s")
            except Exception:
                log.exception("recording the time-out of chunk %s failed", self.id)


@app.task(name="server.evaluate_chunk", Request=ChunkRequest)
def evaluate_chunk_task(args: dict, names: list[str]) -> dict:
    # Errors travel as values: a raising header task would leave the chord body never called.
    plan = _plan(args)
    try:
        if not liveness.beat(database(), plan.evaluation_id, plan.delivery_id):
            return {"error": "the evaluation was re-queued; this chunk's chord is void"}  # skip at once
    except OperationalError as exc:  # the database is down: compute anyway, the merge retries
        log.warning("chunk of evaluation %s: heartbeat failed: %s", plan.evaluation_id, exc)
    try:
        with liveness.heartbeat(database(), plan):
            stats = base64.b64encode(evaluation.evaluate_chunk(plan, names)).decode()
    except (Exception, SoftTimeLimitExceeded) as exc:
        log.exception("chunk of evaluation %s failed", args["evaluation_id"])
        return {"error": evaluation.failure_message(exc)}
    try:
        liveness.chunk_finished(database(), plan.evaluation_id, plan.delivery_id)
    except OperationalError as exc:  # the merge step counts every chunk as reported anyway
        log.warning("chunk of evaluation %s: progress not recorded: %s", plan.evaluation_id, exc)
    return {"stats": stats}


@app.task(name="server.merge_chunks", bind=True, autoretry_for=(OperationalError,), retry_backoff=True,
          max_retries=5)
def merge_chunks_task(self, chunks: list[dict], args: dict) -> str:
    plan = _plan(args, fetch=False)
    # From here the chord has nothing outstanding: if this step's outcome is never recorded
    # (PostgreSQL down beyond the retries, worker lost), the silent claim is re-queued promptly.
    if not liveness.chunk_finished(database(), plan.evaluation_id, plan.delivery_id, all_done=True):
        return "discarded"
    with liveness.heartbeat(database(), plan):
        errors = [c["error"] for c in chunks if "error" in c]
        if errors:
            return _failed(plan, errors[0])
        try:
            results = evaluation.finish_chunks(plan, [base64.b64decode(c["stats"]) for c in chunks])
        except (Exception, SoftTimeLimitExceeded) as exc:  # noqa: BLE001
            return _failed(plan, evaluation.failure_message(exc))
        finished = evaluation.record_success(database(), plan, results)
    return _recorded(plan, finished)


@app.task(name="server.sweep")
def sweep_task() -> dict:
    dispatcher = CeleryDispatcher()
    counts = outbox.sweep(database(), dispatcher, settings)
    fresh, gave_up = liveness.requeue_silent(database(), dispatcher.broker_run_id())
    counts["silent_requeued"], counts["silent_gave_up"] = len(fresh), gave_up
    counts["published"] += outbox.publish(database(), dispatcher, fresh)
    counts["rescore_queued"] = rescore.feed(database(), dispatcher)
    return counts
