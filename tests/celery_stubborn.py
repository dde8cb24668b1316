"""A task for tests/test_time_limits.py, loaded into a real worker with ``--include``: it claims
an evaluation like ``server.evaluate`` (same request class, so the hard-limit hook records the
time-out) and then ignores the soft time limit, as code stuck in a C extension or catching
every exception would. Only the hard limit can stop it."""

from __future__ import annotations

import logging
import time

from celery.exceptions import SoftTimeLimitExceeded

from server.services import evaluation
from server.worker.celery_app import EvaluateRequest, app, database, settings

log = logging.getLogger(__name__)


@app.task(name="tests.stubborn_evaluate", bind=True, Request=EvaluateRequest)
def stubborn_evaluate(self, evaluation_id: int, seconds: float) -> str:
    # The soft limit (1 s) can fire while the claim opens the process's first database connection
    # on a loaded machine: ignore it there too, as a task that ignores it would.
    while True:
        try:
            claimed = evaluation.claim(database(), settings, evaluation_id, self.request.id)
            break
        except SoftTimeLimitExceeded:
            log.warning("stubborn task: ignoring the soft time limit during the claim")
    if claimed is None:
        return "skipped"
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            time.sleep(0.05)
        except SoftTimeLimitExceeded:
            log.warning("stubborn task: ignoring the soft time limit")
    log.warning("stubborn task: ran to the end")
    return "ran to the end"
