"""The 3D tasks through the production shape: PostgreSQL, Redis, a real Celery worker and
``posetrack-server serve`` (the embedded server's 3D tests are in test_server_3d.py)."""

from __future__ import annotations

import orjson
import pytest
from server3d import CHALLENGE, EVALUATE, TASKS, auth, data_3d, members_of, zip_members  # noqa: F401  (data_3d: the data fixture)
from server_helpers import (
    api_server,
    celery_worker,
    evaluation_shape,
    fresh_board,
    fresh_postgres_database,
    fresh_redis_db,
    normalised,
    run_cli_here,
    server_env,
    submit,
    wait_status,
    zip_folder,
)

# --- the Celery worker ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stack(tmp_path_factory, data):
    """PostgreSQL, Redis, a real ``celery worker`` and ``posetrack-server serve``; GT loaded with
    the CLI; chords would start at 1 sequence (the 3D tasks must still run as one task)."""
    data_dir = tmp_path_factory.mktemp("celery3d")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(data_dir, database_url, broker, chord_min_sequences=1, chord_chunk_sequences=1,
                         daily_quota=100, write_rate_per_minute=0)
        assert run_cli_here(["migrate"], env).returncode == 0
        tokens = {}
        for name, extra in (("carol", []), ("root", ["--admin"])):
            created = run_cli_here(["create-user", name, "--team", f"team-{name}", *extra], env)
            assert created.returncode == 0, created.stderr
            tokens[name] = created.stdout.strip().splitlines()[-1]
        for task in TASKS:
            loaded = run_cli_here(["load-gt", "--challenge", CHALLENGE, "--task", task, "--split", "test",
                              str(data[(task, "test")] / "gt")], env)
            assert loaded.returncode == 0, loaded.stderr
        with celery_worker(env, data_dir / "worker.log") as worker, \
                api_server(env, data_dir / "api.log", embedded=False) as base:
            import httpx

            with httpx.Client(timeout=30) as client:
                yield {"base": base, "tokens": tokens, "client": client, "worker": worker, "env": env}


@pytest.mark.services
@pytest.mark.parametrize("task", TASKS)
def test_celery_result_equals_the_evaluator_as_one_task(stack, data, task):
    token = stack["tokens"]["carol"]
    response = submit(stack["client"], stack["base"], token, CHALLENGE, task, "test", zip_folder(data[(task, "pred")]))
    assert response.status_code == 202, response.text
    body = wait_status(stack["client"], stack["base"], response.json()["id"], token=token)
    assert (body["status"], body["error"]) == ("finished", None)
    assert body["results"] == normalised(EVALUATE[task](data[(task, "test")] / "gt", data[(task, "pred")]))
    assert evaluation_shape(stack["env"], response.json()["id"]) == ("finished", None, 0)  # one task, no chord


@pytest.mark.services
def test_celery_invalid_3d_upload_is_422_and_never_reaches_the_worker(stack, data):
    token = stack["tokens"]["carol"]
    members = members_of(data[("hand-3d", "pred")])
    name = sorted(members)[1]
    doc = orjson.loads(members[name])
    doc["frames"][1]["camera"]["fx"] = -1
    members[name] = orjson.dumps(doc)
    response = submit(stack["client"], stack["base"], token, CHALLENGE, "hand-3d", "test", zip_members(members))
    assert response.status_code == 422
    assert {"file": name, "path": "frames[1].camera.fx", "found": "-1", "expected": "a finite number > 0"} \
        in response.json()["errors"]


@pytest.mark.services
def test_celery_leaderboard_and_forced_rescore(stack, data):
    carol, root = stack["tokens"]["carol"], stack["tokens"]["root"]
    client, base = stack["client"], stack["base"]
    worse = submit(client, base, carol, CHALLENGE, "body-3d", "test", zip_folder(data[("body-3d", "worse")]),
                   method_name="worse").json()["id"]
    better = submit(client, base, carol, CHALLENGE, "body-3d", "test", zip_folder(data[("body-3d", "pred")]),
                    method_name="baseline").json()["id"]
    finished = wait_status(client, base, worse, token=carol)
    assert finished["status"] == "finished"
    assert wait_status(client, base, better, token=carol)["status"] == "finished"
    # the board may be served from before the worker's commit for up to the staleness bound
    rows = fresh_board(lambda: client.get(f"{base}/api/v1/challenges/{CHALLENGE}/leaderboard",
                                          params={"task": "body-3d"}).json()["rows"],
                       lambda found: len(found) >= 2)
    values = [r["metrics"]["mpjpe"] for r in rows]
    assert len(rows) >= 2 and values == sorted(values) and rows[-1]["submission_id"] == worse
    response = client.post(f"{base}/api/v1/admin/submissions/{worse}/reevaluate?force=true", headers=auth(root))
    assert response.status_code == 202 and response.json()["queued"] is True
    again = wait_status(client, base, worse, token=carol)
    assert again["status"] == "finished" and again["results"] == finished["results"]
