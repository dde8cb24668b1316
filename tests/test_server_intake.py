"""Upload intake in spawned processes (``POSETRACK_INTAKE_PROCESSES``, the Celery deployment's
default): the serving process only receives the upload. Against a real ``serve`` with intake
and one without it (same PostgreSQL, Redis and Celery worker): the same 202 / 422 / 409 answers,
accepted uploads evaluate to the offline numbers, the upload is unpacked and validated in the
intake process (not the serving one), and an intake process that dies is replaced without a
duplicate submission."""

from __future__ import annotations

import os
import signal
import time

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    api_server,
    broken_upload,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    normalised,
    offline_results,
    prepare_database,
    server_env,
    submit,
    wait_status,
    zip_folder,
)

from server.settings import Settings

pytestmark = pytest.mark.services

CHALLENGE, TASK, SPLIT = "intake", "pose-tracking", "test"


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    work = tmp_path_factory.mktemp("intake")
    basic = data_path("poseval", "basic")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        settings = Settings(database_url=database_url, broker_url=broker, data_dir=work, write_rate_per_minute=0)
        db, _admin, token, _ = prepare_database(settings, [(CHALLENGE, TASK, SPLIT, basic / "gt", "posetrack")])
        db.dispose()
        env = server_env(work, database_url, broker, write_rate_per_minute=0, sweep_interval_seconds=2)
        with celery_worker({**env, "POSETRACK_WORKER_NICE": "3"}, work / "worker.log", concurrency=1) as worker, \
                api_server(env, work / "intake.log", embedded=False) as pooled, \
                api_server({**env, "POSETRACK_INTAKE_PROCESSES": "0"}, work / "thread.log", embedded=False) as threaded:
            yield {"pooled": pooled, "threaded": threaded, "token": token, "basic": basic, "worker": worker}


def _nice(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        stat = fh.read()
    return int(stat[stat.rindex(")") + 2:].split()[16])


def _process_table() -> dict[int, tuple[int, str]]:
    table = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as fh:
                    cmd = fh.read().replace(b"\0", b" ").decode()
                with open(f"/proc/{entry}/stat") as fh:
                    stat = fh.read()
            except OSError:
                continue
            table[int(entry)] = (int(stat[stat.rindex(")") + 2:].split()[1]), cmd)
    return table


def _serve_root(port: str) -> int:
    root = [pid for pid, (_, cmd) in _process_table().items() if "server.cli serve" in cmd and f"--port {port}" in cmd]
    assert len(root) == 1
    return root[0]


def _spawned_children(port: str) -> list[int]:
    """The processes the ``serve --port PORT`` process spawned (its intake processes)."""
    root = _serve_root(port)
    return [pid for pid, (parent, cmd) in _process_table().items() if parent == root and "spawn_main" in cmd]


def test_an_accepted_upload_evaluates_like_the_offline_evaluator(servers, tmp_path):
    basic = servers["basic"]
    with httpx.Client(timeout=60) as client:
        response = submit(client, servers["pooled"], servers["token"], CHALLENGE, TASK, SPLIT, zip_folder(basic / "pred"))
        assert response.status_code == 202, response.text
        body = wait_status(client, servers["pooled"], response.json()["id"], token=servers["token"])
    assert (body["status"], body["error"]) == ("finished", None)
    offline = offline_results(basic / "gt", basic / "pred", "posetrack", TASK, tmp_path / "r.json")
    assert normalised(body["results"]) == normalised(offline)


def test_invalid_uploads_get_the_same_answer_with_and_without_intake_processes(servers):
    basic = servers["basic"]
    not_a_zip = b"PK\x03\x04 not really a zip"
    with httpx.Client(timeout=60) as client:
        for payload, status in ((broken_upload(basic), 422), (not_a_zip, 422)):
            answers = [submit(client, servers[name], servers["token"], CHALLENGE, TASK, SPLIT, payload)
                       for name in ("pooled", "threaded")]
            assert [a.status_code for a in answers] == [status, status], [a.text for a in answers]
            assert answers[0].json() == answers[1].json()
        paths = {e["path"] for e in submit(client, servers["pooled"], servers["token"], CHALLENGE, TASK, SPLIT,
                                           broken_upload(basic)).json()["errors"]}
    assert {"annotations[0].keypoints[3]", "annotations[1].scores"} <= paths


def test_idempotency_keys_work_through_the_intake_processes(servers):
    payload = zip_folder(servers["basic"] / "pred")
    with httpx.Client(timeout=60) as client:
        answers = [client.post(f"{servers['pooled']}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/"
                               "submissions", headers={"Authorization": f"Bearer {servers['token']}",
                                                       "Idempotency-Key": "intake-key-1"},
                               data={"method_name": "keyed"}, files={"file": ("s.zip", f)})
                   for f in (payload, payload, payload + b"x")]
    assert [a.status_code for a in answers] == [202, 202, 409], [a.text for a in answers]
    assert answers[0].json()["id"] == answers[1].json()["id"]
    assert answers[1].headers.get("Idempotent-Replayed") == "true"


def test_an_intake_process_that_dies_is_replaced_without_a_duplicate(servers):
    port = servers["pooled"].rsplit(":", 1)[1]
    children = _spawned_children(port)
    assert len(children) == 1, children  # POSETRACK_INTAKE_PROCESSES=1, started with the server
    os.kill(children[0], signal.SIGKILL)
    time.sleep(0.5)
    payload = zip_folder(servers["basic"] / "pred")
    url = f"{servers['pooled']}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/submissions"
    headers = {"Authorization": f"Bearer {servers['token']}", "Idempotency-Key": "after-a-kill"}
    with httpx.Client(timeout=60) as client:
        for _ in range(3):  # a 503 says the upload may have been stored: the documented retry
            response = client.post(url, headers=headers, data={"method_name": "after a kill"},
                                   files={"file": ("s.zip", payload)})
            if response.status_code != 503:
                break
            assert "Idempotency-Key" in response.json()["detail"]
        assert response.status_code == 202, response.text
        mine = client.get(f"{servers['pooled']}/api/v1/me/submissions",
                          headers={"Authorization": f"Bearer {servers['token']}"}).json()
    assert sum(1 for s in mine if s.get("method_name") == "after a kill") == 1
    replaced = _spawned_children(port)
    assert len(replaced) == 1 and replaced[0] != children[0]


def test_intake_and_worker_processes_run_below_the_serving_process(servers):
    """POSETRACK_INTAKE_NICE (default 10) and POSETRACK_WORKER_NICE (3 here): when the cores are
    busy, the serving process is scheduled first."""
    port = servers["pooled"].rsplit(":", 1)[1]
    (child,) = _spawned_children(port)
    assert _nice(child) == min(19, _nice(_serve_root(port)) + 10)
    worker = servers["worker"].popen.pid
    assert _nice(worker) == min(19, os.nice(0) + 3)
