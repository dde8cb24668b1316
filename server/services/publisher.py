"""Publishing after a commit, off the request path.

Once a submission's transaction has committed, its outbox row guarantees the message goes out
(the sweep re-sends unpublished rows after ``outbox_retry_seconds``), so nothing after the
COMMIT may turn the answer into an error, and no request may wait on the broker: a frozen Redis
(SIGSTOP) used to hold each upload for as long as it was frozen, and a dead one for Celery's
~19 s reconnect, while holding a database connection.

``after_commit(db, dispatcher, ids)``: an in-process dispatcher (the embedded worker's queue
never blocks) is published to at once; any other is handed to one background thread per
dispatcher, which publishes in order and exits when idle. Failures are logged and left to the
sweep.
"""

from __future__ import annotations

import logging
import queue
import threading
import weakref

from ..db import Database
from . import outbox

log = logging.getLogger(__name__)

IDLE_SECONDS = 5.0  # a publisher thread with nothing to do for this long exits (a new one starts on demand)


class BackgroundPublisher:
    def __init__(self, db: Database, dispatcher):
        self.db, self.dispatcher = db, dispatcher
        self._queue: queue.Queue[int] = queue.Queue()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def submit(self, message_ids: list[int]) -> None:
        for message_id in message_ids:
            self._queue.put(message_id)
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="outbox-publisher", daemon=True)
                self._thread.start()

    def _run(self) -> None:
        while True:
            try:
                message_id = self._queue.get(timeout=IDLE_SECONDS)
            except queue.Empty:
                with self._lock:
                    if self._queue.empty():  # a submit() racing with the exit starts a new thread
                        self._thread = None
                        return
                continue
            try:
                _publish_quietly(self.db, self.dispatcher, [message_id])
            finally:
                self._queue.task_done()

    def wait_idle(self, timeout: float) -> bool:
        """For tests and shutdown: True once everything submitted so far was attempted."""
        import time

        deadline = time.monotonic() + timeout
        while self._queue.unfinished_tasks:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True


def _publish_quietly(db: Database, dispatcher, message_ids: list[int]) -> None:
    try:
        outbox.publish(db, dispatcher, message_ids)
    except Exception as exc:  # noqa: BLE001 - committed: the sweep publishes the row later
        log.warning("publishing outbox %s after the commit failed (the sweep retries): %s: %s",
                    message_ids, type(exc).__name__, exc)


_PUBLISHERS: weakref.WeakKeyDictionary[object, BackgroundPublisher] = weakref.WeakKeyDictionary()
_PUBLISHERS_LOCK = threading.Lock()


def publisher_for(db: Database, dispatcher) -> BackgroundPublisher:
    with _PUBLISHERS_LOCK:
        found = _PUBLISHERS.get(dispatcher)
        if found is None or found.db is not db:
            found = _PUBLISHERS[dispatcher] = BackgroundPublisher(db, dispatcher)
        return found


def after_commit(db: Database, dispatcher, message_ids: list[int]) -> None:
    """Publish committed outbox rows without letting a failure or a slow broker reach the caller."""
    if not message_ids:
        return
    if getattr(dispatcher, "name", "") == "embedded":
        _publish_quietly(db, dispatcher, message_ids)
    else:
        publisher_for(db, dispatcher).submit(message_ids)


def wait_idle(dispatcher, timeout: float) -> bool:
    """For tests: True once everything handed to ``dispatcher``'s background publisher was attempted."""
    with _PUBLISHERS_LOCK:
        found = _PUBLISHERS.get(dispatcher)
    return found is None or found.wait_idle(timeout)
