"""A claim nobody works on any more is re-queued within seconds, not after the 2000 s lease
(services/evaluation/liveness.py), with the production shape: PostgreSQL, Redis, real ``celery
worker`` subprocesses with the default lease (2000 s) and visibility timeout (3600 s).

- the whole worker SIGKILLed mid-evaluation (its message is Redis' to restore only after the
  visibility timeout): the silent claim is re-queued and finished by another worker;
- a chord whose Redis restarted without persistence (chunk messages and chord counter gone):
  the broker's new run id gives it away and the evaluation is re-queued and finished.

Each ends with exactly one finished evaluation, equal to the offline evaluator's result.
"""

from __future__ import annotations

import shutil
import time

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    Process,
    api_server,
    celery_worker,
    free_port,
    fresh_postgres_database,
    fresh_redis_db,
    offline_results,
    run_cli_here,
    server_env,
    submit,
    wait_status,
    zip_folder,
)

pytestmark = pytest.mark.services

COPIES = 30  # 90 sequences: a few seconds of evaluation, time to kill something in the middle
PROMPT = 75.0  # seconds: silence window (30 s) + sweep + the evaluation again, far below the lease


@pytest.fixture(scope="module")
def many(tmp_path_factory):
    root = tmp_path_factory.mktemp("many")
    source = data_path("poseval", "basic")
    for part in ("gt", "pred"):
        (root / part).mkdir()
        for k in range(COPIES):
            for path in sorted((source / part).glob("*.json")):
                shutil.copyfile(path, root / part / f"{path.stem}_c{k:02d}.json")
    return root


def _prepare(env, many) -> str:
    assert run_cli_here(["migrate"], env).returncode == 0
    created = run_cli_here(["create-user", "carol", "--team", "team-c"], env)
    assert created.returncode == 0, created.stderr
    loaded = run_cli_here(["load-gt", "--challenge", "lost", "--task", "pose-tracking", "--split", "test",
                      str(many / "gt")], env)
    assert loaded.returncode == 0, loaded.stderr
    return created.stdout.strip().splitlines()[-1]


def _evaluations(database_url: str, submission_id: int) -> list[tuple]:
    import sqlalchemy as sa

    engine = sa.create_engine(database_url)
    try:
        with engine.connect() as connection:
            return connection.execute(sa.text(
                "SELECT status, chunks_total, chunks_done, claimed_by FROM evaluations WHERE submission_id = :s"),
                {"s": submission_id}).all()
    finally:
        engine.dispose()


def _wait_for(database_url: str, submission_id: int, condition, timeout: float = 60) -> list[tuple]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rows = _evaluations(database_url, submission_id)
        if rows and condition(rows[0]):
            return rows
        time.sleep(0.02)
    raise TimeoutError(f"evaluation of {submission_id} never reached the state: {_evaluations(database_url, submission_id)}")


def _assert_finished_once(client, base, token, database_url, submission_id, many, tmp_path, started: float):
    body = wait_status(client, base, submission_id, timeout=PROMPT, token=token)
    took = time.monotonic() - started
    assert (body["status"], body["error"]) == ("finished", None), body
    assert took < PROMPT  # the lease is 2000 s
    rows = _evaluations(database_url, submission_id)
    assert [row[0] for row in rows] == ["finished"]  # one evaluation, finished once
    expected = offline_results(many / "gt", many / "pred", "posetrack", "pose-tracking", tmp_path / "offline.json")
    assert body["results"] == expected
    return took


def test_a_worker_killed_mid_evaluation_is_requeued_within_seconds(tmp_path, many):
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(tmp_path, database_url, broker, sweep_interval_seconds=1, daily_quota=100,
                         write_rate_per_minute=0)
        token = _prepare(env, many)
        with api_server(env, tmp_path / "api.log", embedded=False) as base, httpx.Client(timeout=60) as client:
            with celery_worker(env, tmp_path / "w1.log") as first:
                response = submit(client, base, token, "lost", "pose-tracking", "test", zip_folder(many / "pred"))
                assert response.status_code == 202, response.text
                submission_id = response.json()["id"]
                _wait_for(database_url, submission_id, lambda row: row[0] == "running")
                first.kill()  # the whole worker, children included: no one acknowledges or records
                killed = time.monotonic()
            assert _evaluations(database_url, submission_id)[0][0] == "running"
            with celery_worker(env, tmp_path / "w2.log") as second:
                took = _assert_finished_once(client, base, token, database_url, submission_id, many, tmp_path, killed)
                assert "fell silent" in second.log()
    print(f"worker SIGKILLed mid-evaluation: finished {took:.1f} s later (lease 2000 s)")


def _redis_server(port: int, log_path) -> Process:
    process = Process([shutil.which("redis-server"), "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
                      {}, log_path)
    deadline = time.monotonic() + 10
    while "Ready to accept connections" not in process.log():
        if time.monotonic() > deadline:
            raise RuntimeError(process.log())
        time.sleep(0.05)
    return process


@pytest.mark.skipif(shutil.which("redis-server") is None, reason="needs redis-server to run a Redis of its own")
def test_a_chord_whose_redis_restarted_is_requeued_within_seconds(tmp_path, many):
    port = free_port()
    redis_process = _redis_server(port, tmp_path / "redis1.log")
    try:
        with fresh_postgres_database() as database_url:
            env = server_env(tmp_path, database_url, f"redis://127.0.0.1:{port}/0", sweep_interval_seconds=1,
                             daily_quota=100, write_rate_per_minute=0, chord_min_sequences=3, chord_chunk_sequences=10)
            token = _prepare(env, many)
            with api_server(env, tmp_path / "api.log", embedded=False) as base, httpx.Client(timeout=60) as client, \
                    celery_worker(env, tmp_path / "worker.log") as worker:
                response = submit(client, base, token, "lost", "pose-tracking", "test", zip_folder(many / "pred"))
                assert response.status_code == 202, response.text
                submission_id = response.json()["id"]
                rows = _wait_for(database_url, submission_id, lambda row: row[0] == "running" and (row[2] or 0) >= 1)
                assert rows[0][1] == 9  # nine chunks of ten sequences
                redis_process.kill()  # no persistence: queued chunks and the chord's counter are gone
                redis_process.stop()
                restarted = time.monotonic()
                redis_process = _redis_server(port, tmp_path / "redis2.log")
                took = _assert_finished_once(client, base, token, database_url, submission_id, many, tmp_path,
                                             restarted)
                assert "fell silent" in worker.log()
    finally:
        redis_process.kill()
        redis_process.stop()
    print(f"chord's Redis restarted: finished {took:.1f} s later (lease 2000 s)")
