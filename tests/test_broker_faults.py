"""A frozen and a dead broker, with the production shape (``posetrack-server serve`` and a
``celery worker`` as processes, PostgreSQL, a redis-server of our own on a free port, which is
the only process ever stopped): no request waits on the broker.

* Redis frozen (SIGSTOP: it accepts connections and never answers) -> uploads are 202 within a
  few seconds (they used to block for as long as Redis was frozen), ``/health`` says the
  broker is in error within its bound, reads are fast; after SIGCONT every upload is evaluated.
* Redis dead -> the same (uploads used to take ~19 s each, ``/health`` and reads 16-19 s)."""

from __future__ import annotations

import signal
import time

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    prepare_database,
    server_env,
    wait_status,
    zip_folder,
)
from test_reliability_services import OwnRedis

pytestmark = pytest.mark.services
BASIC = data_path("poseval", "basic")
FAST = dict(sweep_interval_seconds=1, outbox_retry_seconds=1, queued_republish_seconds=30,
            broker_restore_interval_seconds=1, task_soft_time_limit=60, task_hard_time_limit=70,
            broker_visibility_timeout=80, write_rate_per_minute=0)
UPLOAD_BOUND = 8.0  # seconds: the 3-sequence upload takes 0.4-2.5 s on the loaded shared machine
READ_BOUND = 2.5  # /health waits at most ~1 s for its first background ping


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from server.settings import Settings

    data_dir = tmp_path_factory.mktemp("broker-faults")
    broker = OwnRedis(tmp_path_factory.mktemp("redis"))
    broker.start()
    try:
        with fresh_postgres_database() as database_url:
            settings = Settings(database_url=database_url, broker_url=broker.url, data_dir=data_dir, daily_quota=100,
                                total_quota=100, **FAST)
            db, _admin, token, _ = prepare_database(settings, [("b", "pose-tracking", "test", BASIC / "gt", "posetrack")])
            env = server_env(data_dir, database_url, broker.url, **FAST)
            with api_server(env, data_dir / "api.log", embedded=False) as base:
                yield {"base": base, "broker": broker, "token": token, "dir": data_dir, "env": env, "db": db}
            db.dispose()
    finally:
        if broker.popen is not None and broker.popen.poll() is None:
            broker.popen.send_signal(signal.SIGCONT)
        broker.kill()


def timed(call):
    start = time.monotonic()
    response = call()
    return response, time.monotonic() - start


def upload(stack) -> tuple[httpx.Response, float]:
    return timed(lambda: httpx.post(
        f"{stack['base']}/api/v1/challenges/b/tasks/pose-tracking/splits/test/submissions",
        headers={"Authorization": f"Bearer {stack['token']}"}, data={"method_name": "broker fault"},
        files={"file": ("s.zip", zip_folder(BASIC / "pred"), "application/zip")}, timeout=120))


def reads(stack, submission_id: int) -> list[tuple[int, float]]:
    headers = {"Authorization": f"Bearer {stack['token']}"}
    out = []
    for url in ("/health", f"/api/v1/submissions/{submission_id}", "/health"):
        response, seconds = timed(lambda url=url: httpx.get(stack["base"] + url, headers=headers, timeout=120))
        out.append((response.status_code, seconds))
    return out


def check_fast(stack, label: str, uploads: int = 3) -> list[int]:
    ids, slow, times = [], [], []
    for _ in range(uploads):
        response, seconds = upload(stack)
        assert response.status_code == 202, response.text
        ids.append(response.json()["id"])
        if seconds > UPLOAD_BOUND:
            slow.append(f"upload {seconds:.1f} s")
        times.append(round(seconds, 2))
    measured = reads(stack, ids[0])
    _health, submission, health_again = measured
    slow += [f"read {seconds:.1f} s" for _, seconds in measured if seconds > READ_BOUND]
    assert slow == [], f"{label}: {slow} (uploads {times})"
    assert submission[0] == 200
    # The broker is reported in error without any request waiting on it: /health reads the
    # background probe, whose outcome is at most interval + 2 timeouts + 1 s (5 s) old.
    deadline = time.monotonic() + 10
    while health_again[0] != 503 and time.monotonic() < deadline:
        time.sleep(0.5)
        health_again = reads(stack, ids[0])[2]
        assert health_again[1] <= READ_BOUND, f"{label}: /health took {health_again[1]:.1f} s"
    assert health_again[0] == 503
    print(f"{label}: uploads 202 in {times} s, reads {[f'{s:.2f} s' for _, s in measured]}")
    return ids


def test_frozen_redis_never_holds_a_request_and_everything_is_evaluated_after_sigcont(stack):
    broker = stack["broker"]
    with celery_worker(stack["env"], stack["dir"] / "frozen.log", concurrency=2):
        assert httpx.get(stack["base"] + "/health", timeout=10).status_code == 200
        broker.popen.send_signal(signal.SIGSTOP)
        try:
            ids = check_fast(stack, "frozen")
            time.sleep(3)  # frozen for a while: publishes in the background time out meanwhile
        finally:
            broker.popen.send_signal(signal.SIGCONT)
        client = httpx.Client(base_url=stack["base"], timeout=30)
        bodies = [wait_status(client, "", i, token=stack["token"], timeout=120) for i in ids]
    assert [b["status"] for b in bodies] == ["finished"] * len(ids)


def test_dead_redis_never_holds_a_request_and_everything_is_evaluated_after_restart(stack):
    broker = stack["broker"]
    broker.kill()
    ids = check_fast(stack, "dead")
    broker.start()
    with celery_worker(stack["env"], stack["dir"] / "dead.log", concurrency=2):
        client = httpx.Client(base_url=stack["base"], timeout=30)
        bodies = [wait_status(client, "", i, token=stack["token"], timeout=120) for i in ids]
    assert [b["status"] for b in bodies] == ["finished"] * len(ids)
