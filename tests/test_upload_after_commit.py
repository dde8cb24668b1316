"""An outage that starts right after a submission's COMMIT (a TCP proxy of our own between the
API and PostgreSQL cuts every API connection after the COMMIT's reply and refuses new ones for
a few seconds): the upload is 202 with its id (it was 503 "nothing was stored", although the
submission was kept and evaluated), exactly one submission exists, a retry with the same
Idempotency-Key returns the same id, and the submission is evaluated once (the outbox row is
published by the sweep once the database is back).

And when the COMMIT's reply itself is lost (outcome unknown to the API): a 503 that says the
submission may have been stored, and the retry with the same key returns it; no duplicate."""

from __future__ import annotations

import time

import pytest
from conftest import data_path
from pg_proxy import PgProxy
from server_helpers import (
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    prepare_database,
    server_env,
    wait_status,
    zip_folder,
)
from sqlalchemy import func, select

from server.models import Evaluation, OutboxMessage, Submission

pytestmark = pytest.mark.services
BASIC = data_path("poseval", "basic")
FAST = dict(sweep_interval_seconds=1, outbox_retry_seconds=1, queued_republish_seconds=30,
            broker_restore_interval_seconds=1, task_soft_time_limit=60, task_hard_time_limit=70,
            broker_visibility_timeout=80)
URL = "/api/v1/challenges/k/tasks/pose-tracking/splits/test/submissions"


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from fastapi.testclient import TestClient

    from server.api.app import create_app
    from server.settings import Settings

    data_dir = tmp_path_factory.mktemp("after-commit")
    proxy = PgProxy(5432)
    try:
        with fresh_postgres_database() as direct_url, fresh_redis_db() as broker:
            proxied = (direct_url.replace("127.0.0.1:5432", f"127.0.0.1:{proxy.port}")
                       + "?sslmode=disable&gssencmode=disable&connect_timeout=2")
            direct = Settings(database_url=direct_url, broker_url=broker, data_dir=data_dir, daily_quota=3,
                              total_quota=3, write_rate_per_minute=0, **FAST)
            db, _admin, token, _ = prepare_database(direct, [("k", "pose-tracking", "test", BASIC / "gt", "posetrack")])
            settings = direct.model_copy(update={"database_url": proxied})
            with TestClient(create_app(settings)) as client:
                yield {"client": client, "db": db, "proxy": proxy, "token": token, "dir": data_dir,
                       "env": server_env(data_dir, direct_url, broker, **FAST)}
            db.dispose()
    finally:
        proxy.close()


def upload(stack, key: str | None):
    headers = {"Authorization": f"Bearer {stack['token']}"}
    if key:
        headers["Idempotency-Key"] = key
    return stack["client"].post(URL, headers=headers, data={"method_name": "after commit"},
                                files={"file": ("s.zip", zip_folder(BASIC / "pred"), "application/zip")})


def counts(db) -> tuple[int, int]:
    with db.read_session() as session:
        return (session.scalar(select(func.count()).select_from(Submission)),
                session.scalar(select(func.count()).select_from(Evaluation)))


def wait_outage_over(proxy) -> None:
    while proxy.in_outage():
        time.sleep(0.1)


def test_an_outage_right_after_the_commit_still_answers_202_and_a_retry_returns_the_same_id(stack):
    proxy = stack["proxy"]
    proxy.cut_after_commit_of(b"INSERT INTO submissions", outage_seconds=3)
    first = upload(stack, "retry-me-1")
    assert proxy.cuts == 1, "the proxy never saw the submission's COMMIT"
    assert first.status_code == 202, first.text
    submission_id = first.json()["id"]
    assert counts(stack["db"]) == (1, 1)
    wait_outage_over(proxy)
    again = upload(stack, "retry-me-1")
    assert (again.status_code, again.json()["id"], again.headers.get("idempotent-replayed")) == (202, submission_id, "true")
    assert counts(stack["db"]) == (1, 1)
    with celery_worker(stack["env"], stack["dir"] / "after-commit.log"):
        body = wait_status(stack["client"], "", submission_id, token=stack["token"], timeout=90)
    assert body["status"] == "finished"
    assert counts(stack["db"]) == (1, 1)
    with stack["db"].read_session() as session:
        published = session.scalars(select(OutboxMessage.published_at)).all()
    assert len(published) == 1 and published[0] is not None


def test_a_lost_commit_reply_is_a_503_that_says_so_and_the_keyed_retry_returns_the_stored_submission(stack):
    proxy = stack["proxy"]
    before = counts(stack["db"])[0]
    proxy.cut_after_commit_of(b"INSERT INTO submissions", outage_seconds=2, lose_reply=True)
    first = upload(stack, "retry-me-2")
    assert proxy.cuts == 2
    assert first.status_code == 503, first.text
    assert "may have been stored" in first.json()["detail"] and first.headers["retry-after"] == "5"
    assert counts(stack["db"])[0] == before + 1  # the COMMIT was applied
    wait_outage_over(proxy)
    again = upload(stack, "retry-me-2")
    assert again.status_code == 202 and again.headers.get("idempotent-replayed") == "true", again.text
    with stack["db"].read_session() as session:
        stored = session.scalar(select(Submission.id).where(Submission.idempotency_key == "retry-me-2"))
    assert again.json()["id"] == stored
    assert counts(stack["db"])[0] == before + 1


def test_the_same_key_with_another_file_is_a_conflict_and_the_quota_does_not_block_a_replay(stack):
    """The quota is 3: the replay of an accepted upload is answered even when it is used up."""
    while counts(stack["db"])[0] < 3:
        assert upload(stack, None).status_code == 202
    assert upload(stack, None).status_code == 429
    replay = upload(stack, "retry-me-1")
    assert replay.status_code == 202 and replay.headers.get("idempotent-replayed") == "true"
    other = stack["client"].post(URL, headers={"Authorization": f"Bearer {stack['token']}", "Idempotency-Key": "retry-me-1"},
                                 data={"method_name": "other file"},
                                 files={"file": ("s.zip", zip_folder(BASIC / "pred", prefix="x/"), "application/zip")})
    assert other.status_code == 409 and "different file" in other.json()["detail"]
    bad = stack["client"].post(URL, headers={"Authorization": f"Bearer {stack['token']}", "Idempotency-Key": "a b"},
                               data={"method_name": "bad key"},
                               files={"file": ("s.zip", zip_folder(BASIC / "pred"), "application/zip")})
    assert bad.status_code == 422 and bad.json()["errors"][0]["path"] == "Idempotency-Key"
