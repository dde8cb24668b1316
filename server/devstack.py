"""A local server stack for tests and benchmarks: fresh PostgreSQL databases and Redis dbs, and
real ``celery worker`` / ``posetrack-server serve`` subprocesses on free loopback ports.

PostgreSQL: 127.0.0.1:5432 (user postgres, trust auth), a new database per session, dropped
afterwards. Redis: 127.0.0.1:6379, a db number claimed per session by a lock key, flushed.
``bench/`` and ``tests/server_helpers.py`` use it; nothing in the server imports it.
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

REPO_ROOT = Path(__file__).resolve().parent.parent  # the checkout: the processes run from it
PG_ADMIN_DSN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres connect_timeout=2"
REDIS_DBS = range(1, 16)  # dedicated to the server tests (0 is left to a developer's own server); a test claims one
REDIS_CLAIM_WAIT = 300


class StackUnavailable(RuntimeError):
    """PostgreSQL or Redis cannot be reached, or no Redis db is free (the message says which)."""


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
        raise StackUnavailable(reason)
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
    """Yield the URL of a Redis db claimed for this test (a lock key, so concurrent tests and test
    sessions never share a queue), flushed before and after use."""
    import redis

    if reason := redis_reachable():
        raise StackUnavailable(reason)
    owner = uuid.uuid4().hex
    deadline = time.monotonic() + REDIS_CLAIM_WAIT
    while True:  # several pytest processes (xdist) and sessions share the server: wait for a free db
        for db in REDIS_DBS:
            client = redis.Redis(host="127.0.0.1", port=6379, db=db)
            if client.set("posetrack-test-session", owner, nx=True, ex=1800):
                break
            client.close()
        else:
            if time.monotonic() > deadline:
                # Not a skip: the service is there, the run asked too much of it.
                raise RuntimeError(f"every Redis db in {list(REDIS_DBS)} at 127.0.0.1:6379 stayed claimed by other "
                                   f"tests for {REDIS_CLAIM_WAIT} s (key posetrack-test-session; claims expire "
                                   "after 30 min): fewer pytest workers (PYTEST_WORKERS) or a Redis of its own")
            time.sleep(0.2)
            continue
        break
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
        self._log = open(log_path, "wb")  # noqa: SIM115  (open while the process runs; stop() closes it)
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


# --- a migrated database with accounts and GTs, and test data ---------------------------------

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


def degraded_copy(source: Path, target: Path, keep_every: int = 2) -> Path:
    """Predictions with only every ``keep_every``-th person kept: a worse, still valid submission."""
    import orjson

    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob("*.json")):
        doc = orjson.loads(path.read_bytes())
        doc["annotations"] = doc["annotations"][::keep_every]
        (target / path.name).write_bytes(orjson.dumps(doc))
    return target
