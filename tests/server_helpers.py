"""Fixtures and helpers for the server tests: real PostgreSQL / Redis / celery worker / uvicorn.

PostgreSQL: a fresh database per test session via psycopg against 127.0.0.1:5432 (user postgres,
trust auth), dropped afterwards. Redis: 127.0.0.1:6379 with a dedicated db number (flushed).
Tests needing them skip with the reason when the service is unreachable.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
import zipfile
from contextlib import ExitStack, contextmanager
from pathlib import Path

import httpx
import pytest

from server import devstack
from server.devstack import (  # noqa: F401  (the stack helpers the server tests use)
    REPO_ROOT,
    Process,
    StackUnavailable,
    api_server,
    celery_worker,
    degraded_copy,
    free_port,
    make_settings,
    postgres_reachable,
    prepare_database,
    redis_reachable,
    run_cli,
    server_env,
    zip_folder,
)


@contextmanager
def fresh_postgres_database():
    """``devstack.fresh_postgres_database``; the test skips, with the reason, when PostgreSQL is down."""
    with _skip_unavailable(devstack.fresh_postgres_database()) as url:
        yield url


@contextmanager
def fresh_redis_db():
    """``devstack.fresh_redis_db``; the test skips, with the reason, when Redis is down or full."""
    with _skip_unavailable(devstack.fresh_redis_db()) as url:
        yield url


@contextmanager
def _skip_unavailable(context):
    """Enter ``context``; a :class:`StackUnavailable` on entry skips the test with its message."""
    with ExitStack() as stack:
        try:
            value = stack.enter_context(context)
        except StackUnavailable as exc:
            pytest.skip(str(exc))
        yield value


def run_cli_here(args: list[str], env: dict) -> subprocess.CompletedProcess:
    """:func:`run_cli` without the process: the same ``posetrack-server`` command (click, its
    settings from ``env``'s ``POSETRACK_*`` variables) run in this process. For the set-up steps
    of the service tests (migrate, create-user, load-gt): a process start costs about 1 s of CPU,
    and tests/test_server_cli.py runs the commands themselves as processes."""
    import os

    from click.testing import CliRunner

    from server.cli import cli

    ours = {k: v for k, v in env.items() if k.startswith("POSETRACK_")}
    others = {k: None for k in os.environ if k.startswith("POSETRACK_") and k not in ours}
    result = CliRunner().invoke(cli, args, env={**others, **ours}, catch_exceptions=False)
    return subprocess.CompletedProcess(["posetrack-server", *args], result.exit_code, result.stdout, result.stderr)


def evaluation_shape(env: dict, submission_id: int) -> tuple[str, int | None, int]:
    """(status, chunks_total, chunks_done) of the submission's newest evaluation, as the database
    holds them: ``chunks_total`` is None for one ``server.evaluate`` task and the chunk count for a
    chord. Read from the database, not from Celery's result backend (publishes ignore results)
    or the worker's log. ``env`` is a :func:`server_env` with a database."""
    from sqlalchemy import select

    from server.db import Database
    from server.models import Evaluation

    db = Database(env["POSETRACK_DATABASE_URL"])
    try:
        with db.read_session() as session:
            row = session.execute(select(Evaluation.status, Evaluation.chunks_total, Evaluation.chunks_done)
                                  .where(Evaluation.submission_id == submission_id)
                                  .order_by(Evaluation.id.desc())).first()
    finally:
        db.dispose()
    if row is None:
        raise AssertionError(f"submission {submission_id} has no evaluation")
    return tuple(row)


def submit(client, base: str, token: str, challenge: str, task: str, split: str, payload: bytes,
           filename: str = "submission.zip", **form) -> httpx.Response:
    data = {"method_name": "test method", **{k: str(v) for k, v in form.items()}}
    return client.post(f"{base}/api/v1/challenges/{challenge}/tasks/{task}/splits/{split}/submissions",
                       headers={"Authorization": f"Bearer {token}"}, data=data,
                       files={"file": (filename, payload, "application/octet-stream")})


def fresh_board(read, ready, timeout: float = 10.0):
    """``read()`` until ``ready(its result)`` or ``timeout``; the last result. A board changed by
    another process (a Celery worker finishing) may be served from before the change for up to
    POSETRACK_LEADERBOARD_STALE_SECONDS while its re-check runs in the background."""
    deadline = time.monotonic() + timeout
    while not ready(result := read()) and time.monotonic() < deadline:
        time.sleep(0.1)
    return result


def wait_status(client, base: str, submission_id: int, statuses=("finished", "failed"), timeout: float = 60,
                token: str | None = None) -> dict:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"{base}/api/v1/submissions/{submission_id}", headers=headers).json()
        if body.get("status") in statuses:
            return body
        if time.monotonic() > deadline:
            raise TimeoutError(f"submission {submission_id} still {body.get('status')} after {timeout} s: {body}")
        time.sleep(0.02)


def normalised(results: dict) -> dict:
    """The evaluator's JSON as served (orjson round trip: NaN -> null)."""
    import orjson

    return orjson.loads(orjson.dumps(results, option=orjson.OPT_SERIALIZE_NUMPY))


# --- an embedded (SQLite + in-process worker) app for API tests -------------------------------

from dataclasses import dataclass  # noqa: E402


@dataclass
class EmbeddedEnv:
    client: object  # fastapi TestClient
    settings: object
    db: object
    admin_token: str
    user_token: str
    other_token: str


@contextmanager
def embedded_env(data_dir: Path, gts, *, start_worker: bool = True, **overrides):
    """The app on SQLite; with ``start_worker=False`` queued work waits for :func:`drain`."""
    from fastapi.testclient import TestClient

    from server.api.app import create_app

    settings = make_settings(data_dir, **overrides)
    db, admin_token, user_token, other_token = prepare_database(settings, gts)
    with TestClient(create_app(settings, start_worker=start_worker)) as client:
        yield EmbeddedEnv(client, settings, db, admin_token, user_token, other_token)
    db.dispose()


def offline_results(gt: Path, pred: Path, protocol: str, task: str, out: Path) -> dict:
    """What ``posetrack-eval evaluate --per-sequence`` writes for the same files."""
    import orjson

    done = subprocess.run([sys.executable, "-m", "evaluator.cli", "evaluate", str(gt), str(pred), "--protocol", protocol,
                           "--tasks", task, "--per-sequence", "--output-json", str(out), "-q"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return orjson.loads(out.read_bytes())


def drain(env: EmbeddedEnv) -> list[str]:
    """Run every message waiting in the embedded dispatcher's queue in this thread."""
    from server.services import evaluation

    dispatcher = env.client.app.state.runtime.dispatcher
    outcomes = []
    while not dispatcher.queue.empty():
        evaluation_id, delivery = dispatcher.take()
        outcomes.append(evaluation.run_in_process(env.db, env.settings, evaluation_id, delivery))
    return outcomes


# --- 3D tasks (body-3d, hand-3d) ----------------------------------------------------------------

def synth3d_split(task: str, out: Path, *, seed: int, sequences: int = 3, frames: int = 20) -> Path:
    """A small seeded synthetic 3D split (what ``posetrack-baselines synth3d`` writes): ``out/gt``
    and ``out/evidence``."""
    if task == "body-3d":
        from baselines.lift3d.heldout import write_body_split as write
    else:
        from baselines.hands.synthetic import write_hand_split as write
    write(out, num_sequences=sequences, frames_per_sequence=frames, seed=seed)
    return out


def baseline_3d(task: str, evidence: Path, out: Path) -> Path:
    """The task's 3D baseline (lift3d / hand25d, their commands' defaults) on ``evidence``."""
    from server.demo import run_baseline_3d

    run_baseline_3d(task, evidence, out)
    return out


def shifted_3d(task: str, source: Path, target: Path, millimetres: float) -> Path:
    """A copy of 3D predictions with every 3D point but the first (the root of ``h36m17`` and of
    the hand) moved by ``millimetres`` along x: a worse, still valid submission, also after root
    alignment."""
    import orjson

    key, people = ("joints_3d", "people") if task == "body-3d" else ("keypoints_3d", "hands")
    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob("*.json")):
        doc = orjson.loads(path.read_bytes())
        for frame in doc["frames"]:
            for entry in frame[people]:
                entry[key] = [entry[key][0]] + [[x + millimetres, y, z] for x, y, z in entry[key][1:]]
        (target / path.name).write_bytes(orjson.dumps(doc))
    return target


def broken_upload(basic: Path) -> bytes:
    """The ``basic`` case's predictions zipped, the first file with a boolean coordinate and a
    string for its scores: an upload every intake path must refuse with the same problems."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        for k, path in enumerate(sorted((basic / "pred").glob("*.json"))):
            doc = json.loads(path.read_text())
            if k == 0:
                doc["annotations"][0]["keypoints"][3] = True  # a boolean coordinate
                doc["annotations"][1]["scores"] = "high"
            bundle.writestr(path.name, json.dumps(doc))
    return buffer.getvalue()
