"""Shared fixtures. Test data (conformance cases, the CMU clip) lives in ``tests/data`` (see its README)."""

from __future__ import annotations

import os
from pathlib import Path

import server  # noqa: F401  (sets the server's garbage-collector thresholds: the tests run its code)

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_ROOT = REPO_ROOT / "tests" / "data"

# numba's compile cache (``cache=True``) lives beside the sources by default, where a fresh clone
# starts cold; a directory under .venv keeps it across runs (a cold compile of the multicut
# kernels takes about a minute). Set before any test module imports numba, which reads it on
# import; inherited by the server and worker subprocesses. scripts/test sets the same directory.
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO_ROOT / ".venv" / "numba-cache"))


def data_path(*parts: str) -> Path:
    """Path inside ``tests/data``. The data is part of the repository, so a missing path is an error."""
    path = DATA_ROOT.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"test data missing from the repository: {path}")
    return path


# --- longest files first ---------------------------------------------------------------------
# scripts/test spreads whole files over processes (xdist --dist loadfile), handing them out in
# collection order; a few files wait on servers for a minute or more, and started last they ran
# alone for the last two minutes of the run. So files are collected longest first (longest-
# processing-time scheduling), by the times in tests/file_seconds.json, the same order on every
# machine. A file it does not list takes its time from pytest's cache, where every run records
# each file's time. The record of a cold run (numba compiling, a new .venv) is not a good order:
# a clone's second run ordered by it took 6 min 14 s, by the committed times 5 min 1 s. Refresh
# the committed times from a warm run: `cp .pytest_cache/v/posetrack/file-seconds tests/file_seconds.json`.
DURATIONS_KEY = "posetrack/file-seconds"
COMMITTED_DURATIONS = REPO_ROOT / "tests" / "file_seconds.json"


def pytest_collection_modifyitems(session, config, items):
    import json

    cache = getattr(config, "cache", None)
    seconds = dict(cache.get(DURATIONS_KEY, {})) if cache is not None else {}
    if COMMITTED_DURATIONS.is_file():
        seconds.update(json.loads(COMMITTED_DURATIONS.read_text()))
    # A stable sort: a file's tests keep their order, and files of equal time theirs.
    items.sort(key=lambda item: -seconds.get(_file_of(item.nodeid), 0.0))


def _file_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


_file_seconds: dict[str, float] = {}  # this run's time per file (setup, call and teardown)


def pytest_runtest_logreport(report):
    # With xdist, the controller's hook sees every phase of every worker's tests.
    path = _file_of(report.nodeid)
    _file_seconds[path] = _file_seconds.get(path, 0.0) + report.duration


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    cache = getattr(config, "cache", None)
    if cache is None or hasattr(config, "workerinput") or not _file_seconds:  # xdist workers: the controller records
        return
    seconds = dict(cache.get(DURATIONS_KEY, {}))
    seconds.update({path: round(total, 2) for path, total in _file_seconds.items()})
    cache.set(DURATIONS_KEY, seconds)
