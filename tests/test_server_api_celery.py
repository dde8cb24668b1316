"""The production shape: PostgreSQL, Redis broker, a real ``celery worker`` subprocess and
``posetrack-server serve`` over HTTP on loopback. Small submissions run as one task; large ones
(here: >= 3 sequences) as a chord over chunks, whose merged result must equal one process."""

from __future__ import annotations

import json
import shutil

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    api_server,
    celery_worker,
    evaluation_shape,
    fresh_board,
    fresh_postgres_database,
    fresh_redis_db,
    offline_results,
    run_cli_here,
    server_env,
    submit,
    wait_status,
    zip_folder,
)

from server.tasks import TASKS

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


@pytest.fixture(scope="module")
def two_sequences(tmp_path_factory, basic):
    """The first two sequences of ``basic`` (GT and predictions): below the chord threshold."""
    root = tmp_path_factory.mktemp("two")
    for part in ("gt", "pred"):
        (root / part).mkdir()
        for path in sorted((basic / part).glob("*.json"))[:2]:
            shutil.copyfile(path, root / part / path.name)
    return root


@pytest.fixture(scope="module")
def stack(tmp_path_factory, basic, two_sequences):
    data_dir = tmp_path_factory.mktemp("celery")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(data_dir, database_url, broker, chord_min_sequences=3, chord_chunk_sequences=2, daily_quota=100,
                         write_rate_per_minute=0)
        assert run_cli_here(["migrate"], env).returncode == 0
        created = run_cli_here(["create-user", "carol", "--team", "team-c"], env)
        assert created.returncode == 0, created.stderr
        token = created.stdout.strip().splitlines()[-1]
        for args in (["--challenge", "conf", "--task", "pose-tracking", "--split", "test", "--protocol", "poseval",
                      str(basic / "gt")],
                     ["--challenge", "conf", "--task", "pose-estimation", "--split", "test", "--protocol", "poseval",
                      str(basic / "gt")],
                     ["--challenge", "small", "--task", "pose-tracking", "--split", "test", str(two_sequences / "gt")]):
            loaded = run_cli_here(["load-gt", *args], env)
            assert loaded.returncode == 0, loaded.stderr
        with celery_worker(env, data_dir / "worker.log") as worker, \
                api_server(env, data_dir / "api.log", embedded=False) as base, httpx.Client(timeout=30) as client:
            yield {"base": base, "token": token, "client": client, "worker": worker, "env": env}


def test_health_reports_database_and_broker_ok(stack):
    response = stack["client"].get(f"{stack['base']}/health")
    assert response.json() == {"status": "ok", "database": "ok", "broker": "ok"}


def test_single_task_result_equals_the_offline_evaluator(stack, two_sequences, tmp_path):
    response = submit(stack["client"], stack["base"], stack["token"], "small", "pose-tracking", "test",
                      zip_folder(two_sequences / "pred"))
    assert response.status_code == 202
    body = wait_status(stack["client"], stack["base"], response.json()["id"], token=stack["token"])
    assert (body["status"], body["error"]) == ("finished", None)
    expected = offline_results(two_sequences / "gt", two_sequences / "pred", "posetrack", "pose-tracking",
                               tmp_path / "r.json")
    assert body["results"] == expected


def test_chord_result_equals_the_offline_evaluator(stack, basic, tmp_path):
    response = submit(stack["client"], stack["base"], stack["token"], "conf", "pose-tracking", "test",
                      zip_folder(basic / "pred"))
    body = wait_status(stack["client"], stack["base"], response.json()["id"], token=stack["token"])
    assert (body["status"], body["error"]) == ("finished", None)
    expected = offline_results(basic / "gt", basic / "pred", "poseval", "pose-tracking", tmp_path / "r.json")
    assert body["results"] == expected
    assert evaluation_shape(stack["env"], response.json()["id"]) == ("finished", 2, 2)  # a chord of 2 chunks


@pytest.mark.parametrize("task,metric,key", [("pose-estimation", "ap", "ap"), ("pose-tracking", "mota", "mota"),
                                             ("pose-tracking", "motp", "motp_2017")])
def test_poseval_conformance_numbers_through_celery(stack, basic, task, metric, key):
    response = submit(stack["client"], stack["base"], stack["token"], "conf", task, "test", zip_folder(basic / "pred"))
    body = wait_status(stack["client"], stack["base"], response.json()["id"], token=stack["token"])
    expected = json.loads((basic / "expected.json").read_text())
    section = body["results"]["pose_estimation" if task == "pose-estimation" else "pose_tracking"][metric]
    assert [section[n] for n in expected["index_order"]] == pytest.approx(expected["total"][key], abs=1e-6)


def test_leaderboard_lists_finished_submissions_with_team_and_metrics(stack):
    # A board changed by another process (the worker) is served from before the change while its
    # background re-check runs (within the staleness bound); a later read has the rows
    # (docs/server.md, POSETRACK_LEADERBOARD_CACHE_SECONDS).
    board = fresh_board(lambda: stack["client"].get(f"{stack['base']}/api/v1/challenges/small/leaderboard",
                                                    params={"task": "pose-tracking", "split": "test"}).json(),
                        lambda found: found["rows"], timeout=5)
    assert board["rows"] and all(row["team"] == "team-c" for row in board["rows"])
    assert list(board["rows"][0]["metrics"]) == [m.key for m in TASKS["pose-tracking"].metrics]
    assert {"mota", "motp", "precision", "recall", "hota", "idf1", "mota.Head"} <= set(board["rows"][0]["metrics"])
