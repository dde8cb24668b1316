"""Fixtures and helpers for the server tests: real PostgreSQL / Redis / celery worker / uvicorn.

PostgreSQL: a fresh database per test session via psycopg against 127.0.0.1:5432 (user postgres,
trust auth), dropped afterwards. Redis: 127.0.0.1:6379 with a dedicated db number (flushed).
Tests needing them skip with the reason when the service is unreachable.
"""

from __future__ import annotations

import io
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
import zipfile
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
PG_ADMIN_DSN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres connect_timeout=2"
REDIS_DBS = range(8, 16)  # dedicated to the server tests; each test session claims one


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def postgres_reachable() -> str | None:
    try:
        import psycopg

        with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as connection:
            connection.execute("SELECT 1")
        return None
    except Exception as exc:  # noqa: BLE001
        return (f"PostgreSQL unreachable at 127.0.0.1:5432 ({type(exc).__name__}: {exc}); scripts/test starts it "
                "(scripts/services: pg_ctlcluster ... main start)")


def redis_reachable() -> str | None:
    try:
        import redis

        redis.Redis(host="127.0.0.1", port=6379, socket_timeout=1, socket_connect_timeout=1).ping()
        return None
    except Exception as exc:  # noqa: BLE001
        return (f"Redis unreachable at 127.0.0.1:6379 ({type(exc).__name__}: {exc}); scripts/test starts it "
                "(scripts/services: redis-server --daemonize yes --port 6379)")


@contextmanager
def fresh_postgres_database():
    """Yield the SQLAlchemy URL of a new empty database; drop it afterwards."""
    import psycopg

    if reason := postgres_reachable():
        pytest.skip(reason)
    name = f"posetrack_test_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as connection:
        connection.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    finally:
        with psycopg.connect(PG_ADMIN_DSN, autocommit=True) as connection:
            connection.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@contextmanager
def fresh_redis_db():
    """Yield the URL of a Redis db claimed for this test session (a lock key, so concurrent test
    sessions never share a queue), flushed before and after use."""
    import redis

    if reason := redis_reachable():
        pytest.skip(reason)
    owner = uuid.uuid4().hex
    for db in REDIS_DBS:
        client = redis.Redis(host="127.0.0.1", port=6379, db=db)
        if client.set("posetrack-test-session", owner, nx=True, ex=1800):
            break
    else:
        pytest.skip(f"every Redis db in {list(REDIS_DBS)} at 127.0.0.1:6379 is claimed by another test session "
                    "(key posetrack-test-session; claims expire after 30 min)")
    for key in client.keys("*"):
        if key != b"posetrack-test-session":
            client.delete(key)
    try:
        yield f"redis://127.0.0.1:6379/{db}"
    finally:
        client.flushdb()
        client.close()


def server_env(data_dir: Path, database_url: str | None = None, broker_url: str | None = None, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("POSETRACK_")}
    env["POSETRACK_DATA_DIR"] = str(data_dir)
    if database_url:
        env["POSETRACK_DATABASE_URL"] = database_url
    if broker_url:
        env["POSETRACK_BROKER_URL"] = broker_url
    for key, value in extra.items():
        env[f"POSETRACK_{key.upper()}"] = str(value)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_cli(args: list[str], env: dict, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", *args], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=timeout)


class Process:
    """A subprocess whose output goes to a log file; stopped with SIGTERM, then SIGKILL."""

    def __init__(self, args: list[str], env: dict, log_path: Path):
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 -- the process writes it until stop() closes it
        self.popen = subprocess.Popen(args, env=env, cwd=REPO_ROOT, stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_for_log(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return
            if self.popen.poll() is not None:
                raise RuntimeError(f"process exited ({self.popen.returncode}):\n{self.log()[-3000:]}")
            time.sleep(0.1)
        raise TimeoutError(f"{text!r} not seen within {timeout} s:\n{self.log()[-3000:]}")

    def kill(self, sig=signal.SIGKILL) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, sig)
            self.popen.wait(10)

    def stop(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGTERM)
            try:
                self.popen.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        self._log.close()


@contextmanager
def celery_worker(env: dict, log_path: Path, concurrency: int = 1):
    """A real ``celery worker`` subprocess (prefork) with the beat sweep embedded."""
    worker = Process([sys.executable, "-m", "celery", "-A", "server.worker.celery_app", "worker",
                      "--loglevel=info", f"--concurrency={concurrency}", "-Q", "posetrack", "--beat",
                      "--without-gossip", "--without-mingle", "--without-heartbeat",
                      "-s", str(log_path.with_suffix(".beat"))], env, log_path)
    try:
        worker.wait_for_log("ready.", timeout=60)
        yield worker
    finally:
        worker.stop()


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


@contextmanager
def api_server(env: dict, log_path: Path, *, embedded: bool, extra_args: list[str] = ()):
    """``posetrack-server serve`` on a free loopback port (``extra_args`` appended, e.g.
    ``["--processes", "2"]``); yields its base URL."""
    port = free_port()
    args = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port), *extra_args]
    if embedded:
        args.append("--embedded")
    server = Process(args, env, log_path)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{base}/health", timeout=1).status_code in (200, 503):
                    break
            except httpx.TransportError:
                pass
            if server.popen.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start:\n{server.log()[-3000:]}")
            time.sleep(0.1)
        yield base
    finally:
        server.stop()


def zip_folder(folder: Path, prefix: str = "") -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for path in sorted(folder.glob("*.json")):
            bundle.write(path, prefix + path.name)
    return buffer.getvalue()


def submit(client, base: str, token: str, challenge: str, task: str, split: str, payload: bytes,
           filename: str = "submission.zip", **form) -> httpx.Response:
    data = {"method_name": "test method", **{k: str(v) for k, v in form.items()}}
    return client.post(f"{base}/api/v1/challenges/{challenge}/tasks/{task}/splits/{split}/submissions",
                       headers={"Authorization": f"Bearer {token}"}, data=data,
                       files={"file": (filename, payload, "application/octet-stream")})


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


def make_settings(data_dir: Path, **overrides):
    from server.settings import Settings

    values = dict(embedded=True, data_dir=data_dir, daily_quota=50, total_quota=100, write_rate_per_minute=0,
                  failed_logins_per_minute=0, sweep_interval_seconds=3600)  # limits: off unless a test sets them
    values.update(overrides)
    return Settings(**values)


def prepare_database(settings, gts: list[tuple[str, str, str, Path, str]]):
    """Migrate, create admin/user/other tokens and load the given (challenge, task, split, dir, protocol) GTs."""
    from server import migrate
    from server.db import Database
    from server.services import accounts, catalog

    settings.ensure_dirs()
    migrate.upgrade(settings.resolved_database_url)
    db = Database(settings.resolved_database_url)
    with db.session() as session:
        _, admin_token = accounts.create_user(session, "admin", "hosts", admin=True)
        _, user_token = accounts.create_user(session, "alice", "team-a")
        _, other_token = accounts.create_user(session, "bob", "team-b")
        for challenge, task, split, folder, protocol in gts:
            catalog.load_gt(session, settings, challenge, task, split, folder, protocol=protocol)
    return db, admin_token, user_token, other_token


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


def degraded_copy(source: Path, target: Path, keep_every: int = 2) -> Path:
    """Predictions with only every ``keep_every``-th person kept: a worse, still valid submission."""
    import orjson

    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob("*.json")):
        doc = orjson.loads(path.read_bytes())
        doc["annotations"] = doc["annotations"][::keep_every]
        (target / path.name).write_bytes(orjson.dumps(doc))
    return target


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
