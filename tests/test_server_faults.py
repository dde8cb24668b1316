"""Faults with the real services: a submission made while no worker runs waits in the queue, and
a worker killed (SIGKILL) right after taking a message loses nothing -- the message is
redelivered (acks_late, visibility timeout) and exactly one result is written."""

from __future__ import annotations

import time

import pytest
from conftest import data_path
from server_helpers import (
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    prepare_database,
    submit,
    wait_status,
    zip_folder,
)
from sqlalchemy import func, select

from server.models import Evaluation, ResultRow

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from fastapi.testclient import TestClient
    from server_helpers import server_env

    from server.api.app import create_app
    from server.settings import Settings

    basic = data_path("poseval", "basic")
    data_dir = tmp_path_factory.mktemp("faults")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        limits = dict(task_soft_time_limit=3, task_hard_time_limit=4, broker_visibility_timeout=6,
                      broker_restore_interval_seconds=1)
        settings = Settings(database_url=database_url, broker_url=broker, data_dir=data_dir, daily_quota=50,
                            total_quota=100, write_rate_per_minute=0, **limits)
        db, _admin_token, user_token, _ = prepare_database(
            settings, [("f", "pose-tracking", "test", basic / "gt", "posetrack")])
        env = server_env(data_dir, database_url, broker, **limits)
        with TestClient(create_app(settings)) as client:
            yield {"client": client, "db": db, "token": user_token, "env": env, "dir": data_dir, "basic": basic,
                   "settings": settings}
        db.dispose()


def taken_by_a_worker(client, delivery: str) -> bool:
    """The message is in the broker's unacknowledged set (acks_late: a worker took it and has not
    finished): kombu's Redis transport keeps it in the ``unacked`` hash until the ack. ``client``:
    a redis client kept open."""
    return any(f'"{delivery}"'.encode() in value for value in client.hvals("unacked"))


def hold_restore_lock_as_if_killed_mid_scan(settings) -> None:
    """Take the lock a worker holds while it scans for messages to restore, with the expiry the
    workers are configured with, and never release it: what a worker SIGKILLed mid-scan leaves.
    (With kombu's default expiry, 300 s, nothing was restored for 5 minutes.)"""
    import redis

    from server.worker.celery_app import make_celery

    expire = make_celery(settings).conf.broker_transport_options["unacked_mutex_expire"]
    client = redis.Redis.from_url(settings.broker_url)
    try:
        assert client.lock("unacked_mutex", timeout=expire).acquire(blocking=True, blocking_timeout=10)
    finally:
        client.close()


def result_counts(db, submission_id) -> tuple[int, int]:
    with db.read_session() as session:
        evaluations = session.scalars(select(Evaluation).where(Evaluation.submission_id == submission_id)).all()
        rows = session.scalar(select(func.count()).where(ResultRow.evaluation_id.in_([e.id for e in evaluations])))
        return sum(e.status == "finished" for e in evaluations), rows


def test_submission_made_without_a_worker_is_evaluated_when_one_starts(stack):
    response = submit(stack["client"], "", stack["token"], "f", "pose-tracking", "test", zip_folder(stack["basic"] / "pred"))
    submission_id = response.json()["id"]
    time.sleep(0.5)
    assert stack["client"].get(f"/api/v1/submissions/{submission_id}",
                               headers={"Authorization": f"Bearer {stack['token']}"}).json()["status"] == "queued"
    with celery_worker(stack["env"], stack["dir"] / "w1.log"):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=60)
    assert body["status"] == "finished"


def test_worker_killed_after_taking_the_message_loses_nothing_and_writes_once(stack):
    response = submit(stack["client"], "", stack["token"], "f", "pose-tracking", "test", zip_folder(stack["basic"] / "pred"))
    submission_id = response.json()["id"]
    delivery = f"outbox-{submission_id}"  # one outbox row per submission here
    import redis

    broker = redis.Redis.from_url(stack["env"]["POSETRACK_BROKER_URL"])
    # The evaluation's row locked, so the worker that takes the message waits in its claim and
    # is still running it when it is killed (a task of 0.3 s once finished between two polls).
    # The kill drops its connection; PostgreSQL rolls the claim back.
    with stack["db"].engine.connect() as holder:
        holder.execute(select(Evaluation.id).where(Evaluation.submission_id == submission_id).with_for_update())
        with celery_worker(stack["env"], stack["dir"] / "w2.log") as worker:
            deadline = time.monotonic() + 30
            while not taken_by_a_worker(broker, delivery):
                assert time.monotonic() < deadline, f"no worker took {delivery} within 30 s"
                time.sleep(0.02)
            broker.close()
            hold_restore_lock_as_if_killed_mid_scan(stack["settings"])
            worker.kill()
        holder.rollback()
    with celery_worker(stack["env"], stack["dir"] / "w3.log"):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=90)
    assert (body["status"], body["error"]) == ("finished", None)
    finished, rows = result_counts(stack["db"], submission_id)
    assert finished == 1
    with stack["db"].read_session() as session:
        duplicated = session.execute(
            select(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint, func.count())
            .group_by(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint).having(func.count() > 1)).all()
    assert rows > 0 and duplicated == []
