"""Faults with real processes (celery workers, uvicorn, our own redis-server and PostgreSQL):
Redis restarted while submissions are queued, PostgreSQL stopped under a running API, a worker
SIGKILLed while the evaluation is running, a worker exceeding the hard time limit, duplicate
delivery, and the sweeper re-queueing work whose worker was lost. (A worker killed right after
receiving its message and a queue without workers: tests/test_server_faults.py.)"""

from __future__ import annotations

import json
import time

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    prepare_database,
    server_env,
    submit,
    wait_status,
    zip_folder,
)
from sqlalchemy import func, select, update
from test_reliability_services import OwnPostgres, OwnRedis

from server.models import Evaluation, OutboxMessage, ResultRow, Submission

pytestmark = pytest.mark.services
FAST = dict(sweep_interval_seconds=1, outbox_retry_seconds=1, queued_republish_seconds=3,
            broker_restore_interval_seconds=1, task_soft_time_limit=60, task_hard_time_limit=70,
            broker_visibility_timeout=80)


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def evaluations_of(db, submission_id: int) -> list[tuple[str, int]]:
    """(status, result rows) of every evaluation of a submission."""
    with db.read_session() as session:
        return [(e.status, session.scalar(select(func.count()).where(ResultRow.evaluation_id == e.id)))
                for e in session.scalars(select(Evaluation).where(Evaluation.submission_id == submission_id))]


def duplicated_rows(db) -> list:
    with db.read_session() as session:
        return session.execute(select(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint, func.count())
                               .group_by(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint)
                               .having(func.count() > 1)).all()


@pytest.fixture(scope="module")
def redis_stack(tmp_path_factory):
    """The machine's PostgreSQL (fresh database), our own Redis, an in-process API client."""
    from fastapi.testclient import TestClient

    from server.api.app import create_app
    from server.settings import Settings

    basic = data_path("poseval", "basic")
    data_dir = tmp_path_factory.mktemp("reliability")
    broker = OwnRedis(tmp_path_factory.mktemp("redis"))
    broker.start()
    try:
        with fresh_postgres_database() as database_url:
            settings = Settings(database_url=database_url, broker_url=broker.url, data_dir=data_dir, daily_quota=100,
                                total_quota=100, write_rate_per_minute=0, **FAST)
            db, admin_token, user_token, _ = prepare_database(
                settings, [("r", "pose-tracking", "test", basic / "gt", "posetrack")])
            with TestClient(create_app(settings)) as client:
                yield {"client": client, "db": db, "token": user_token, "admin": admin_token, "broker": broker,
                       "settings": settings, "dir": data_dir, "basic": basic,
                       "env": server_env(data_dir, database_url, broker.url, **FAST)}
            db.dispose()
    finally:
        broker.kill()


def _submit(stack, payload=None, **form) -> int:
    payload = payload or zip_folder(stack["basic"] / "pred")
    response = submit(stack["client"], "", stack["token"], "r", "pose-tracking", "test", payload, **form)
    assert response.status_code == 202, response.text
    # Uploads publish from the outbox in the background (of the intake process that committed
    # them): wait until this one's publish was attempted -- its outbox row records the attempt
    # once the publish returned or failed -- so that the broker's queue says what the test expects.
    submission_id = response.json()["id"]
    deadline = time.monotonic() + 30
    while True:
        with stack["db"].read_session() as session:
            attempts = session.scalar(select(func.max(OutboxMessage.attempts)).join(Evaluation)
                                      .where(Evaluation.submission_id == submission_id))
        if attempts or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert attempts, f"the outbox row of submission {submission_id} was never published"
    return submission_id


def test_redis_restart_with_queued_submissions_loses_none(redis_stack):
    stack, broker = redis_stack, redis_stack["broker"]
    queued = [_submit(stack) for _ in range(3)]
    assert broker.queued() == 3
    broker.kill()  # no persistence: the three messages are gone
    during = _submit(stack)  # accepted while Redis is down: the outbox row waits unpublished
    broker.start()
    assert broker.queued() == 0
    with celery_worker(stack["env"], stack["dir"] / "redis-restart.log", concurrency=2):
        bodies = [wait_status(stack["client"], "", s, token=stack["token"], timeout=120) for s in [*queued, during]]
    assert [b["status"] for b in bodies] == ["finished"] * 4
    for submission_id in [*queued, during]:
        statuses = evaluations_of(stack["db"], submission_id)
        assert len(statuses) == 1 and statuses[0][0] == "finished" and statuses[0][1] > 0
    assert duplicated_rows(stack["db"]) == []


def test_duplicate_delivery_writes_one_result(redis_stack):
    from server.worker.celery_app import CeleryDispatcher, make_celery

    stack = redis_stack
    submission_id = _submit(stack)
    with stack["db"].read_session() as session:
        evaluation_id = session.scalar(select(Evaluation.id).where(Evaluation.submission_id == submission_id))
    dispatcher = CeleryDispatcher(make_celery(stack["settings"]))
    for delivery in ("duplicate-a", "duplicate-b", "duplicate-c"):  # plus the original outbox message
        dispatcher.publish(evaluation_id, delivery)
    with celery_worker(stack["env"], stack["dir"] / "duplicates.log", concurrency=2):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=90)
        # Every delivery taken and acknowledged: nothing queued, nothing unacknowledged (the Redis
        # transport keeps taken-but-unacknowledged messages in the "unacked" hash).
        deadline = time.monotonic() + 60
        while (left := stack["broker"].queued() + stack["broker"].unacked()) and time.monotonic() < deadline:
            time.sleep(0.2)
    assert body["status"] == "finished"
    assert left == 0, f"{left} of the 4 deliveries still queued or unacknowledged"
    with stack["db"].read_session() as session:
        attempts, claimed_by = session.execute(select(Evaluation.attempts, Evaluation.claimed_by)
                                               .where(Evaluation.id == evaluation_id)).one()
    # One delivery claimed it (whichever came first); the other three found it owned and stopped.
    assert attempts == 1 and claimed_by, (attempts, claimed_by)
    assert [status for status, _ in evaluations_of(stack["db"], submission_id)] == ["finished"]
    assert duplicated_rows(stack["db"]) == []


def test_sweeper_requeues_work_whose_worker_was_lost(redis_stack):
    """A worker lost while running and its message gone (no broker redelivery): the lease expires
    and the sweep re-queues under a new delivery id."""
    import redis

    stack = redis_stack
    submission_id = _submit(stack)
    redis.Redis.from_url(stack["broker"].url).delete("posetrack")  # the message is gone
    from server.models import utcnow

    with stack["db"].session() as session:
        session.execute(update(Evaluation).where(Evaluation.submission_id == submission_id).values(
            status="running", claimed_by="outbox-lost", attempts=1, lease_expires_at=utcnow()))
        session.execute(update(Submission).where(Submission.id == submission_id).values(status="running"))
    with celery_worker(stack["env"], stack["dir"] / "sweeper.log"):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=90)
    assert (body["status"], body["error"]) == ("finished", None)
    with stack["db"].read_session() as session:
        messages = session.scalar(select(func.count()).select_from(OutboxMessage).join(Evaluation)
                                  .where(Evaluation.submission_id == submission_id))
        attempts = session.scalar(select(Evaluation.attempts).where(Evaluation.submission_id == submission_id))
    assert (messages, attempts) == (2, 2)


def heavy_predictions(pred_dir, copies: int) -> bytes:
    """The basic predictions with every person repeated ``copies`` times (shifted, new track ids; the validator allows 500 persons per frame):
    valid, and slow enough to evaluate (seconds) to exceed a 1 s hard time limit."""
    import io
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for path in sorted(pred_dir.glob("*.json")):
            doc = json.loads(path.read_text())
            people = []
            for k in range(copies):
                for person in doc["annotations"]:
                    points = [v + 0.7 * k if i % 3 != 2 and v else v for i, v in enumerate(person["keypoints"])]
                    people.append({**person, "track_id": person["track_id"] * 1000 + k, "keypoints": points})
            bundle.writestr(path.name, json.dumps({**doc, "annotations": people}))
    return buffer.getvalue()


def test_hard_time_limit_fails_the_submission_with_a_message_and_counts_against_the_quota(redis_stack):
    stack = redis_stack
    quota_url = "/api/v1/challenges/r/tasks/pose-tracking/splits/test/quota"
    used_before = stack["client"].get(quota_url, headers=auth(stack["token"])).json()["used_total"]
    submission_id = _submit(stack, heavy_predictions(stack["basic"] / "pred", 70))
    assert stack["client"].get(quota_url, headers=auth(stack["token"])).json()["used_total"] == used_before + 1
    env = {**stack["env"], "POSETRACK_TASK_HARD_TIME_LIMIT": "0.3", "POSETRACK_TASK_SOFT_TIME_LIMIT": "0"}  # no soft limit: the hard one acts
    with celery_worker(env, stack["dir"] / "hard-limit.log") as worker:
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=150)
        log = worker.log()
    assert body["status"] == "failed"
    assert body["error"] == "evaluation exceeded the hard time limit of 0.3 s"
    assert "Hard time limit (0.3" in log
    # Time-outs are not refunded (docs/reliability.md, round two).
    assert stack["client"].get(quota_url, headers=auth(stack["token"])).json()["used_total"] == used_before + 1
    assert [status for status, rows in evaluations_of(stack["db"], submission_id)] == ["failed"]
    with stack["db"].read_session() as session:  # failed on the first claim, not after lease expiries
        assert session.scalar(select(Evaluation.attempts).where(Evaluation.submission_id == submission_id)) == 1


def test_hard_time_limit_in_a_chord_chunk_fails_the_evaluation_at_once(redis_stack):
    """A chord of one chunk holding every sequence (chords from 1 sequence; the parent task only
    dispatches, well inside the limit): the chunk killed at the hard limit cannot return a value,
    so the chord never merges; the worker's main process records the failure instead of leaving
    the evaluation ``running`` until its lease expires."""
    stack = redis_stack
    submission_id = _submit(stack, heavy_predictions(stack["basic"] / "pred", 70))
    env = {**stack["env"], "POSETRACK_TASK_HARD_TIME_LIMIT": "0.5", "POSETRACK_TASK_SOFT_TIME_LIMIT": "0",
           "POSETRACK_CHORD_MIN_SEQUENCES": "1", "POSETRACK_CHORD_CHUNK_SEQUENCES": "1000"}
    with celery_worker(env, stack["dir"] / "chunk-limit.log") as worker:
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=150)
        log = worker.log()
    assert "chord of" in log, log[-2000:]
    assert body["status"] == "failed"
    # No soft limit: only the chunk's request hook can record the failure (without it the
    # evaluation stays running until its lease expires).
    assert body["error"] == "an evaluation chunk exceeded the hard time limit of 0.5 s", body["error"]
    assert "Hard time limit (0.5" in log
    assert [status for status, rows in evaluations_of(stack["db"], submission_id)] == ["failed"]
    with stack["db"].read_session() as session:  # failed on the first claim, not after lease expiries
        assert session.scalar(select(Evaluation.attempts).where(Evaluation.submission_id == submission_id)) == 1


def test_worker_killed_mid_evaluation_finishes_after_a_worker_returns_with_one_evaluation(redis_stack):
    """SIGKILL of the worker's process group while the evaluation is ``running`` (a ~2 s
    evaluation, checked in the database): the unacknowledged message comes back after the
    visibility timeout and the redelivery reclaims the evaluation by its delivery id."""
    stack = redis_stack
    submission_id = _submit(stack, heavy_predictions(stack["basic"] / "pred", 70))
    env = {**stack["env"], "POSETRACK_BROKER_VISIBILITY_TIMEOUT": "10", "POSETRACK_TASK_HARD_TIME_LIMIT": "8",
           "POSETRACK_TASK_SOFT_TIME_LIMIT": "7"}

    def status() -> str:
        with stack["db"].read_session() as session:
            return session.scalar(select(Evaluation.status).where(Evaluation.submission_id == submission_id))

    with celery_worker(env, stack["dir"] / "mid-1.log") as worker:
        deadline = time.monotonic() + 30
        while (current := status()) != "running":
            assert time.monotonic() < deadline and current == "queued", current
            time.sleep(0.02)
        time.sleep(0.3)
        assert status() == "running"
        worker.kill()
    with celery_worker(env, stack["dir"] / "mid-2.log"):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=90)
    assert (body["status"], body["error"]) == ("finished", None)
    statuses = evaluations_of(stack["db"], submission_id)
    assert len(statuses) == 1 and statuses[0][0] == "finished" and statuses[0][1] > 0
    with stack["db"].read_session() as session:
        assert session.scalar(select(Evaluation.attempts).where(Evaluation.submission_id == submission_id)) == 2
    assert duplicated_rows(stack["db"]) == []


# --- PostgreSQL stopped under a running API ---------------------------------------------------------

@pytest.fixture(scope="module")
def postgres_stack(tmp_path_factory):
    from server.settings import Settings

    basic = data_path("poseval", "basic")
    postgres = OwnPostgres()
    postgres.start()
    data_dir = tmp_path_factory.mktemp("pg-api")
    try:
        with fresh_redis_db() as broker:
            settings = Settings(database_url=postgres.url, broker_url=broker, data_dir=data_dir, daily_quota=100,
                                total_quota=100, write_rate_per_minute=0)
            db, _admin, user_token, _ = prepare_database(settings, [("p", "pose-tracking", "test", basic / "gt", "posetrack")])
            db.dispose()
            env = server_env(data_dir, postgres.url, broker, write_rate_per_minute=0)
            with api_server(env, data_dir / "api.log", embedded=False) as base:
                yield {"base": base, "postgres": postgres, "token": user_token, "dir": data_dir,
                       "payload": zip_folder(basic / "pred"), "settings": settings}
    finally:
        postgres.remove()


def _stored_files(data_dir) -> int:
    return sum(1 for sub in ("uploads", "submissions") for _ in (data_dir / sub).iterdir())


def _upload(stack) -> httpx.Response:
    return httpx.post(f"{stack['base']}/api/v1/challenges/p/tasks/pose-tracking/splits/test/submissions",
                      headers=auth(stack["token"]), data={"method_name": "pg fault"},
                      files={"file": ("submission.zip", stack["payload"], "application/zip")}, timeout=60)


def test_postgres_stop_gives_503_then_recovers_and_stores_nothing_half(postgres_stack):
    from server.db import Database

    stack = postgres_stack
    assert _upload(stack).status_code == 202
    files_before = _stored_files(stack["dir"])
    stack["postgres"].stop()
    try:
        health = httpx.get(f"{stack['base']}/health", timeout=30)
        assert health.status_code == 503 and health.json()["database"].startswith("error")
        for response in (_upload(stack), httpx.get(f"{stack['base']}/api/v1/submissions/1",
                                                   headers=auth(stack["token"]), timeout=30)):
            assert response.status_code == 503, response.text
            assert response.json()["detail"] == "database unavailable; nothing was stored, retry in a few seconds"
            assert response.headers["retry-after"] == "5"
        assert _stored_files(stack["dir"]) == files_before
    finally:
        stack["postgres"].start()
    deadline = time.monotonic() + 30
    while httpx.get(f"{stack['base']}/health", timeout=30).status_code != 200:
        assert time.monotonic() < deadline, "API did not recover after PostgreSQL came back"
        time.sleep(0.2)
    assert _upload(stack).status_code == 202
    db = Database(stack["settings"].resolved_database_url)
    try:
        with db.read_session() as session:
            submissions = session.scalar(select(func.count()).select_from(Submission))
            messages = session.scalar(select(func.count()).select_from(OutboxMessage))
    finally:
        db.dispose()
    assert (submissions, messages) == (2, 2)
    assert _stored_files(stack["dir"]) == files_before + 2
