"""Automatic rescoring in the production shape: PostgreSQL, Redis, real ``celery worker``
subprocesses, ``posetrack-server serve`` and the CLI.

One flow: three finished submissions; ``load-gt`` with changed files (rescore paused, then
resumed over the API); a new upload overtakes the rescore; the worker is SIGKILLed in the middle
of a rescore and another takes over; every submission ends with exactly one rescored evaluation
and its old one in the history. Then a worker whose evaluator is one minor version newer starts
and rescores every finished submission again; the board shows that version on every row.
"""

from __future__ import annotations

import shutil
import sys
import time

import httpx
import pytest
import sqlalchemy as sa
from conftest import data_path
from server_helpers import (
    Process,
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    offline_results,
    run_cli,
    run_cli_here,
    server_env,
    submit,
    wait_status,
    zip_folder,
)

import evaluator

pytestmark = pytest.mark.services

COPIES = 10  # 30 sequences: about a second per evaluation, time to act in the middle of a rescore


@pytest.fixture(scope="module")
def medium(tmp_path_factory):
    """GT v1 and predictions (30 sequences), and GT v2: the same minus three files."""
    root = tmp_path_factory.mktemp("medium")
    source = data_path("poseval", "basic")
    for part in ("gt", "pred"):
        (root / part).mkdir()
        for k in range(COPIES):
            for path in sorted((source / part).glob("*.json")):
                shutil.copyfile(path, root / part / f"{path.stem}_c{k:02d}.json")
    shutil.copytree(root / "gt", root / "gt2")
    for path in sorted((root / "gt2").glob("*.json"))[-3:]:
        path.unlink()
    return root


def _rows(database_url: str, sql: str, **params) -> list:
    engine = sa.create_engine(database_url)
    try:
        with engine.connect() as connection:
            return connection.execute(sa.text(sql), params).all()
    finally:
        engine.dispose()


def _evaluations(database_url: str) -> list:
    return _rows(database_url, "SELECT e.id, e.submission_id, e.status, e.is_rescore, e.evaluator_version, "
                               "g.content_hash, e.started_at, e.finished_at, e.created_at "
                               "FROM evaluations e JOIN gt_versions g ON g.id = e.gt_version_id ORDER BY e.id")


def _wait(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(what)
        time.sleep(0.02)


def _board(client, base, challenge: str) -> dict[int, dict]:
    body = client.get(f"{base}/api/v1/challenges/{challenge}/leaderboard?task=pose-tracking&split=test").json()
    return {row["submission_id"]: row for row in body["rows"]}


def _board_when(client, base, challenge: str, condition) -> dict | None:
    board = _board(client, base, challenge)
    return board if condition(board) else None


def _patched_worker(env, log_path, version: str) -> Process:
    """A celery worker whose evaluator reports ``version`` (set before anything imports it)."""
    code = ("import sys, evaluator; evaluator.__version__ = sys.argv[1]; from celery.__main__ import main; "
            "sys.argv = ['celery'] + sys.argv[2:]; main()")
    worker = Process([sys.executable, "-c", code, version, "-A", "server.worker.celery_app", "worker",
                      "--loglevel=info", "--concurrency=1", "-Q", "posetrack", "--beat", "--without-gossip",
                      "--without-mingle", "--without-heartbeat", "-s", str(log_path.with_suffix(".beat"))],
                     env, log_path)
    worker.wait_for_log("ready.", timeout=60)
    return worker


def test_gt_reload_and_evaluator_bump_rescore_everything_once(tmp_path, medium):
    basic = data_path("poseval", "basic")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(tmp_path, database_url, broker, sweep_interval_seconds=1, daily_quota=100,
                         write_rate_per_minute=0)
        assert run_cli_here(["migrate"], env).returncode == 0
        created = run_cli_here(["create-user", "root", "--team", "hosts", "--admin"], env)
        admin_token = created.stdout.strip().splitlines()[-1]
        token = run_cli_here(["create-user", "carol", "--team", "team-c"], env).stdout.strip().splitlines()[-1]
        for challenge, gt in (("big", medium / "gt"), ("small", basic / "gt")):
            loaded = run_cli_here(["load-gt", "--challenge", challenge, "--task", "pose-tracking", "--split", "test",
                              str(gt)], env)
            assert loaded.returncode == 0, loaded.stderr
        admin = {"Authorization": f"Bearer {admin_token}"}
        with api_server(env, tmp_path / "api.log", embedded=False) as base, httpx.Client(timeout=60) as client:
            first_context = celery_worker(env, tmp_path / "w1.log")
            first = first_context.__enter__()
            ids = []
            for method in ("first", "second", "third"):
                response = submit(client, base, token, "big", "pose-tracking", "test", zip_folder(medium / "pred"),
                                  method_name=method)
                assert response.status_code == 202, response.text
                ids.append(response.json()["id"])
            for submission_id in ids:
                assert wait_status(client, base, submission_id, timeout=120, token=token)["status"] == "finished"
            old_board = _wait(lambda: _board_when(client, base, "big", lambda b: len(b) == 3), 10,
                              "the board never showed the three submissions")

            # load-gt with changed files, paused: planned, nothing runs, the board is unchanged.
            assert "paused" in run_cli(["rescore", "--pause"], env).stdout
            loaded = run_cli(["load-gt", "--challenge", "big", "--task", "pose-tracking", "--split", "test",
                              str(medium / "gt2")], env)
            assert loaded.returncode == 0, loaded.stderr
            status = run_cli(["rescore", "--status"], env)
            assert "paused" in status.stdout and "3 pending" in status.stdout, status.stdout
            time.sleep(2)  # two sweeps
            assert [e.status for e in _evaluations(database_url) if e.is_rescore] == ["pending"] * 3
            assert _board(client, base, "big") == old_board

            resumed = client.post(f"{base}/api/v1/admin/rescore/resume", headers=admin).json()
            assert resumed["paused"] is False and resumed["total"]["queued"] + resumed["total"]["running"] >= 1
            upload = submit(client, base, token, "small", "pose-tracking", "test", zip_folder(basic / "pred"),
                            method_name="new upload")
            assert upload.status_code == 202, upload.text
            upload_id = upload.json()["id"]
            assert wait_status(client, base, upload_id, timeout=60, token=token)["status"] == "finished"

            # Kill the whole worker while a rescore runs; its message is Redis' only after an hour.
            running = _wait(lambda: [e for e in _evaluations(database_url) if e.is_rescore and e.status == "running"],
                            60, "no rescore seen running")
            first.kill()
            first_context.__exit__(None, None, None)
            with celery_worker(env, tmp_path / "w2.log"):
                progress = _wait(lambda: (p := client.get(f"{base}/api/v1/admin/rescore", headers=admin).json())["done"]
                                 and p, 120, "rescore did not finish after the worker was killed")
            assert progress["total"]["finished"] == 3 and progress["total"]["failed"] == 0

            evaluations = _evaluations(database_url)
            rescores = [e for e in evaluations if e.is_rescore]
            new = next(e for e in evaluations if e.submission_id == upload_id)
            # The upload overtook: at most the one rescore in flight started between its upload and its
            # start, and a later rescore started only after it finished.
            assert sum(new.created_at < e.started_at < new.started_at for e in rescores) <= 1
            assert max(e.started_at for e in rescores) > new.finished_at
            assert running[0].submission_id in ids
            expected = offline_results(medium / "gt2", medium / "pred", "posetrack", "pose-tracking",
                                       tmp_path / "gt2.json")
            new_board = _wait(lambda: _board_when(client, base, "big", lambda b: all(
                row["gt_version"] != old_board[i]["gt_version"] for i, row in b.items())), 10,
                "the board never showed the rescored results")
            for submission_id in ids:
                mine = [e for e in evaluations if e.submission_id == submission_id]
                assert [(e.status, e.is_rescore) for e in mine] == [("finished", False), ("finished", True)]
                assert mine[0].content_hash != mine[1].content_hash
                assert new_board[submission_id]["gt_version"] == mine[1].content_hash[:12]
                assert old_board[submission_id]["gt_version"] == mine[0].content_hash[:12]
                body = wait_status(client, base, submission_id, token=token)
                assert body["results"] == expected
                history = client.get(f"{base}/api/v1/admin/submissions/{submission_id}/evaluations",
                                     headers=admin).json()
                assert [(h["shown"], h["gt_current"]) for h in history] == [(True, True), (False, False)]

            # A worker one minor version newer rescores every finished submission of both splits.
            major, minor, _ = (int(p) for p in evaluator.__version__.split("."))
            newer = f"{major}.{minor + 1}.0"
            third = _patched_worker(env, tmp_path / "w3.log", newer)
            try:
                _wait(lambda: all(row["evaluator_version"] == newer for challenge in ("big", "small")
                                  for row in _board(client, base, challenge).values()), 120,
                      "the board never showed the newer evaluator on every row")
            finally:
                third.stop()
            bumped = [e for e in _evaluations(database_url) if e.evaluator_version == newer]
            assert sorted(e.submission_id for e in bumped) == sorted(ids + [upload_id])
            assert all(e.status == "finished" for e in bumped)
            body = wait_status(client, base, ids[0], token=token)
            assert body["results"]["evaluator_version"] == newer  # computed by the newer evaluator
