"""The embedded worker: threads in the API process that run the same service functions as the
Celery tasks, fed by an in-memory queue; the outbox sweep re-feeds it after a restart."""

from __future__ import annotations

import logging
import queue
import threading

from ..db import Database
from ..services import evaluation, outbox
from ..services.evaluation import liveness, rescore
from ..settings import Settings

log = logging.getLogger(__name__)


class EmbeddedDispatcher:
    name = "embedded"

    def __init__(self):
        self.queue: queue.Queue[tuple[int, str] | None] = queue.Queue()
        self._pending: set[int] = set()  # evaluations waiting in the queue (no duplicates)
        self._lock = threading.Lock()

    def publish(self, evaluation_id: int, delivery: str) -> None:
        with self._lock:
            if evaluation_id in self._pending:
                return
            self._pending.add(evaluation_id)
        self.queue.put((evaluation_id, delivery))

    def take(self) -> tuple[int, str] | None:
        item = self.queue.get()
        if item is not None:
            with self._lock:
                self._pending.discard(item[0])
        return item

    def ping(self) -> str:
        return "embedded"


class EmbeddedWorker:
    """``threads`` worker threads plus one sweeper thread; ``stop()`` drains and joins them."""

    def __init__(self, db: Database, settings: Settings, dispatcher: EmbeddedDispatcher, threads: int = 1,
                 *, poll_seconds: float | None = None):
        # poll_seconds: a stand-alone worker process (no API in-process) polls for queued work.
        self.db, self.settings, self.dispatcher = db, settings, dispatcher
        self.poll_seconds = poll_seconds
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._work, name=f"posetrack-worker-{i}", daemon=True)
                         for i in range(threads)]
        self._threads.append(threading.Thread(target=self._sweep, name="posetrack-sweeper", daemon=True))
        self.processed = 0

    def start(self) -> EmbeddedWorker:
        # Messages of a previous process lived only in memory: publish every queued evaluation again.
        outbox.sweep(self.db, self.dispatcher, self.settings, redeliver_queued=True)
        # A newer evaluator than the one behind finished results: rescore them (in the background).
        rescore.plan_all(self.db)
        self._feed()
        for thread in self._threads:
            thread.start()
        return self

    def _work(self) -> None:
        while not self._stop.is_set():
            item = self.dispatcher.take()
            if item is None:
                break
            evaluation_id, delivery = item
            try:
                outcome = evaluation.run_in_process(self.db, self.settings, evaluation_id, delivery)
                log.info("evaluation %s: %s", evaluation_id, outcome)
            except Exception:
                log.exception("embedded worker: evaluation %s crashed", evaluation_id)
            finally:
                self.processed += 1
            self._feed()

    def _feed(self) -> None:
        try:
            rescore.feed(self.db, self.dispatcher)
        except Exception:
            log.exception("embedded worker: feeding the rescore failed")

    def _sweep(self) -> None:
        interval = self.poll_seconds or self.settings.sweep_interval_seconds
        while not self._stop.wait(interval):
            try:
                outbox.sweep(self.db, self.dispatcher, self.settings, redeliver_queued=self.poll_seconds is not None)
                fresh, _gave_up = liveness.requeue_silent(self.db)
                outbox.publish(self.db, self.dispatcher, fresh)
                rescore.feed(self.db, self.dispatcher)
            except Exception:
                log.exception("embedded sweep failed")

    def join(self) -> None:
        for thread in self._threads:
            thread.join()

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        # One wake-up marker per queue reader; the sweeper waits on the event, not the queue
        # (an extra marker would make a later worker on this queue exit at once).
        for thread in self._threads:
            if thread.name != "posetrack-sweeper":
                self.dispatcher.queue.put(None)
        for thread in self._threads:
            thread.join(timeout)
