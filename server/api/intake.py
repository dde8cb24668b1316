"""Upload intake outside the serving process (``POSETRACK_INTAKE_PROCESSES`` > 0, the Celery
deployment's default).

An API process that stores, unpacks, parses and commits uploads in its own threads makes every
read it serves wait: those threads hold the GIL, and an event loop that gives the GIL up on
each socket call waits up to the switch interval (5 ms) to get it back, several times per
request (docs/reliability.md, "Load"). So the serving process only authenticates the caller,
copies the received file under ``uploads/`` and waits on a future; a spawned intake process
runs :func:`server.services.submissions.accept_upload` on it (quota, store, unpack, validation
in that process, the transaction, the background publish) and sends back the outcome:
``(id, status, replayed)``, or the service error (status, message, every problem) that the
route answers exactly as it would have in-thread.

The intake processes start on first use with this process's settings, never forked from the
threaded server. If one dies while an upload is in it, the upload may or may not have been
committed: the answer is a 503 saying so (a retry with the same ``Idempotency-Key`` is safe);
a pool found broken before the upload was handed over is replaced and the upload sent again.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
import threading
import uuid
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import BinaryIO

from evaluator.errors import Problem

from ..services import errors as service_errors
from ..services.accounts import Principal
from ..services.submissions import Accepted, MethodCard
from ..settings import Settings

log = logging.getLogger(__name__)

_lock = threading.Lock()
_pools: dict[str, ProcessPoolExecutor] = {}  # settings (JSON) -> its pool

# In an intake process: (settings, database, dispatcher), made by _start.
_state: tuple | None = None


def _start(settings_json: str) -> None:
    global _state
    import os

    from ..db import Database
    from ..worker.celery_app import CeleryDispatcher, make_celery

    settings = Settings.model_validate_json(settings_json).model_copy(update={"intake_processes": 0,
                                                                           "validation_processes": 0})
    if settings.intake_nice:
        os.nice(settings.intake_nice)  # the serving process comes first when the cores are busy
    _state = (settings, Database(settings.resolved_database_url), CeleryDispatcher(make_celery(settings)))


def _ready() -> bool:
    return _state is not None


def warm(settings: Settings) -> None:
    """Start the intake processes now (at start-up), so that the first upload does not wait for
    a spawn and its imports; returns at once."""
    pool = _pool(settings)
    for _ in range(settings.intake_processes):
        pool.submit(_ready)


def _accept(principal: Principal, names: tuple[str, str, str], incoming: str, filename: str, card: MethodCard,
            is_baseline: bool, idempotency_key: str | None) -> tuple:
    """In an intake process: accept one upload; plain tuples go back (never an exception)."""
    from sqlalchemy.exc import InterfaceError, OperationalError

    from ..services import catalog, submissions

    settings, db, dispatcher = _state
    try:
        with db.read_session() as session:
            ref = catalog.find_split(session, *names)
        with open(incoming, "rb") as upload:
            accepted = submissions.accept_upload(db, settings, dispatcher, principal, ref, upload, filename, card,
                                                 is_baseline=is_baseline, idempotency_key=idempotency_key)
    except service_errors.ServiceError as exc:
        return ("error", type(exc).__name__, exc.detail,
                [(p.file, p.path, p.found, p.expected, p.severity) for p in exc.errors], exc.retry_after)
    except (OperationalError, InterfaceError) as exc:
        return ("database", type(exc).__name__)
    except Exception as exc:  # a bug: the route answers 500, as it would in-thread
        log.exception("accepting upload %s failed", incoming)
        return ("crash", f"{type(exc).__name__}: {exc}")
    finally:
        Path(incoming).unlink(missing_ok=True)
    return ("ok", accepted.id, accepted.status, accepted.replayed)


def _pool(settings: Settings) -> ProcessPoolExecutor:
    key = settings.model_dump_json()
    with _lock:
        pool = _pools.get(key)
        if pool is None:
            pool = ProcessPoolExecutor(max_workers=settings.intake_processes, initializer=_start, initargs=(key,),
                                       mp_context=multiprocessing.get_context("spawn"))
            _pools[key] = pool
        return pool


def _discard(settings: Settings, broken: ProcessPoolExecutor) -> None:
    with _lock:
        if _pools.get(settings.model_dump_json()) is broken:
            del _pools[settings.model_dump_json()]
    broken.shutdown(wait=False, cancel_futures=True)


def shutdown() -> None:
    with _lock:
        pools = list(_pools.values())
        _pools.clear()
    for pool in pools:
        pool.shutdown(wait=False, cancel_futures=True)


def accept(settings: Settings, principal: Principal, names: tuple[str, str, str], upload: BinaryIO, filename: str,
           card: MethodCard, *, is_baseline: bool, idempotency_key: str | None) -> Accepted:
    """Hand an upload to an intake process and wait for its outcome (in a request thread: the
    wait holds no GIL)."""
    incoming = settings.data_dir / "uploads" / f"incoming-{uuid.uuid4().hex}.part"
    with open(incoming, "wb") as out:
        shutil.copyfileobj(upload, out, 1024 * 1024)
    args = (principal, names, str(incoming), filename, card, is_baseline, idempotency_key)
    try:
        for attempt in (1, 2):
            pool = _pool(settings)
            try:
                future = pool.submit(_accept, *args)
            except (BrokenProcessPool, RuntimeError):  # broken before it got the upload: a fresh pool
                _discard(settings, pool)
                if attempt == 2:
                    raise
                continue
            try:
                outcome = future.result()
            except BrokenProcessPool:
                log.exception("an intake process died with upload %s", incoming.name)
                _discard(settings, pool)
                raise service_errors.Unavailable(
                    "the process accepting the upload died; it may have been stored. Retry with the same "
                    "Idempotency-Key to get its id without a duplicate", retry_after=5) from None
            break
    finally:
        incoming.unlink(missing_ok=True)
    return _outcome(outcome)


def _outcome(outcome: tuple) -> Accepted:
    if outcome[0] == "ok":
        return Accepted(outcome[1], outcome[2], replayed=outcome[3])
    if outcome[0] == "database":
        raise service_errors.Unavailable("database unavailable; nothing was stored, retry in a few seconds",
                                         [Problem("server", "database", outcome[1], "a reachable database")],
                                         retry_after=5)
    if outcome[0] == "crash":
        raise RuntimeError(f"the intake process failed: {outcome[1]}")
    _, name, detail, problems, retry_after = outcome
    error = getattr(service_errors, name, None)
    if not (isinstance(error, type) and issubclass(error, service_errors.ServiceError)):
        error = service_errors.ServiceError
    raise error(detail, [Problem(*fields) for fields in problems], retry_after=retry_after)
