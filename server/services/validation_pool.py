"""Upload validation in worker processes (``POSETRACK_VALIDATION_PROCESSES`` > 0).

Parsing and checking an upload is CPU-bound Python that holds the GIL: done in the API process's
thread pool, it makes every other request of that process (cached leaderboard reads included)
wait behind it (docs/reliability.md, "Load"). With a pool the API process only waits on a future.
The pool's processes are spawned (never forked from the threaded server), start on first use,
and each parses and caches the current GT once. Only the outcome crosses the process boundary:
the sequence count, or the problems of an invalid upload (an embedded worker then parses the
predictions again instead of reusing the request's parse).
"""

from __future__ import annotations

import atexit
import logging
import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from evaluator.errors import Problem

from .errors import InvalidUpload
from .upload_validation import validate

log = logging.getLogger(__name__)

_lock = threading.Lock()
_pool: ProcessPoolExecutor | None = None
_size = 0


def _executor(size: int) -> ProcessPoolExecutor:
    global _pool, _size
    with _lock:
        if _pool is None or _size != size:
            if _pool is not None:
                _pool.shutdown(wait=False, cancel_futures=True)
            _pool = ProcessPoolExecutor(max_workers=size, mp_context=multiprocessing.get_context("spawn"))
            _size = size
        return _pool


def _reset(broken: ProcessPoolExecutor) -> None:
    global _pool
    with _lock:
        if _pool is broken:
            _pool = None
    broken.shutdown(wait=False, cancel_futures=True)


def shutdown() -> None:
    global _pool
    with _lock:
        pool, _pool = _pool, None
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


atexit.register(shutdown)


def _check_in_worker(task: str, gt_dir: str, files_dir: str, protocol: str) -> tuple:
    """Runs in a pool process; plain tuples cross back (exceptions with dataclasses need not)."""
    try:
        count, _pred = validate(task, Path(gt_dir), Path(files_dir), protocol)
    except InvalidUpload as exc:
        return ("invalid", exc.detail, [(p.file, p.path, p.found, p.expected, p.severity) for p in exc.errors])
    return ("ok", count)


def check(processes: int, task: str, gt_dir: Path, files_dir: Path, protocol: str) -> int:
    """Validate in the pool; the number of sequences, or InvalidUpload with every problem.
    A pool whose process died is replaced and the upload validated here instead."""
    pool = _executor(processes)
    try:
        outcome = pool.submit(_check_in_worker, task, str(gt_dir), str(files_dir), protocol).result()
    except BrokenProcessPool:
        log.exception("validation pool broke; validating %s in the API process", files_dir)
        _reset(pool)
        return validate(task, gt_dir, files_dir, protocol)[0]
    if outcome[0] == "invalid":
        raise InvalidUpload(outcome[1], [Problem(*fields) for fields in outcome[2]])
    return int(outcome[1])
