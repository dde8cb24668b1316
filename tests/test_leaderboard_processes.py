"""Several API processes on one PostgreSQL + Redis + Celery deployment (issue 20 item 7): a
finished evaluation shows on every process's leaderboard within the stated bound
(``POSETRACK_LEADERBOARD_STALE_SECONDS``), the worker's precomputed body is the one the API
processes serve, and ``serve --processes 2`` runs two serving processes.

Real processes throughout: two ``posetrack-server serve`` processes on their own ports, one
``serve --processes 2`` (uvicorn workers on one socket, each read on a new connection), one
``celery worker``. Readers request the board continuously on every server while a submission is
evaluated; every read that *started* later than the bound after the submission was seen
finished must list it."""

from __future__ import annotations

import threading
import time

import httpx
import orjson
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

from server.settings import Settings

pytestmark = pytest.mark.services

CHALLENGE, TASK, SPLIT = "multi", "pose-tracking", "test"
TTL, BOUND = 0.5, 1.5
BOARD = f"/api/v1/challenges/{CHALLENGE}/leaderboard?task={TASK}&split={SPLIT}"


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    work = tmp_path_factory.mktemp("multi")
    basic = data_path("poseval", "basic")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        settings = Settings(database_url=database_url, broker_url=broker, data_dir=work, write_rate_per_minute=0)
        db, _admin, token, _ = prepare_database(settings, [(CHALLENGE, TASK, SPLIT, basic / "gt", "posetrack")])
        db.dispose()
        env = server_env(work, database_url, broker, write_rate_per_minute=0, leaderboard_cache_seconds=TTL,
                         leaderboard_stale_seconds=BOUND, sweep_interval_seconds=2)
        with celery_worker(env, work / "worker.log", concurrency=1), \
                api_server(env, work / "a.log", embedded=False) as a, \
                api_server(env, work / "b.log", embedded=False) as b, \
                api_server(env, work / "c.log", embedded=False, extra_args=["--processes", "2"]) as c:
            yield {"servers": {"a": a, "b": b, "c": c}, "token": token, "payload": zip_folder(basic / "pred"),
                   "broker": broker, "database_url": database_url, "logs": work}


class Readers:
    """One thread per server reading the board until stopped: (start, end, submission ids, body)
    per read. Server "c" is read on a new connection each time (either of its processes)."""

    def __init__(self, servers: dict[str, str]):
        self.reads: dict[str, list] = {name: [] for name in servers}
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._run, args=(name, base), daemon=True)
                         for name, base in servers.items()]

    def _run(self, name: str, base: str) -> None:
        client = httpx.Client(timeout=30) if name != "c" else None
        while not self._stop.is_set():
            started = time.monotonic()
            response = (client.get(base + BOARD) if client else httpx.get(base + BOARD, timeout=30))
            assert response.status_code == 200, response.text
            ids = {row["submission_id"] for row in response.json()["rows"]}
            self.reads[name].append((started, time.monotonic(), ids, response.content))
            time.sleep(0.02)

    def __enter__(self):
        for thread in self._threads:
            thread.start()
        return self

    def __exit__(self, *_):
        self._stop.set()
        for thread in self._threads:
            thread.join(30)


def test_a_finished_evaluation_shows_on_every_api_process_within_the_bound(deployment):
    servers, token = deployment["servers"], deployment["token"]
    for base in servers.values():  # every process has the board (without the submission) cached
        assert httpx.get(base + BOARD, timeout=30).json()["rows"] == []
    with Readers(servers) as readers, httpx.Client(timeout=60) as client:
        time.sleep(1.0)
        uploaded = time.monotonic()
        response = submit(client, servers["a"], token, CHALLENGE, TASK, SPLIT, deployment["payload"])
        assert response.status_code == 202, response.text
        submission_id = response.json()["id"]
        body = wait_status(client, servers["b"], submission_id, token=token)
        seen_finished = time.monotonic()  # the commit happened before this
        assert body["status"] == "finished", body
        time.sleep(BOUND + 1.5)
    for name, reads in readers.reads.items():
        before = [ids for _, ended, ids, _ in reads if ended < uploaded]
        after = [ids for started, _, ids, _ in reads if started >= seen_finished + BOUND]
        assert after, f"{name}: no read started after the bound"
        missing = [i for i, ids in enumerate(after) if submission_id not in ids]
        assert not missing, f"{name}: {len(missing)} of {len(after)} reads after the bound lack the submission"
        assert before and all(submission_id not in ids for ids in before)  # it was cached without it
    bodies = {name: reads[-1][3] for name, reads in readers.reads.items()}
    assert len(set(bodies.values())) == 1, "the processes serve different bodies of the same version"


def test_the_worker_precomputes_the_body_that_the_api_processes_serve(deployment):
    import redis
    from sqlalchemy import select

    from server.db import Database
    from server.models import Split

    servers, token = deployment["servers"], deployment["token"]
    with httpx.Client(timeout=60) as client:
        response = submit(client, servers["b"], token, CHALLENGE, TASK, SPLIT, deployment["payload"])
        assert response.status_code == 202, response.text
        assert wait_status(client, servers["b"], response.json()["id"], token=token)["status"] == "finished"
    db = Database(deployment["database_url"])
    try:
        with db.read_session() as session:
            version = session.scalar(select(Split.leaderboard_version))
    finally:
        db.dispose()
    store = redis.Redis.from_url(deployment["broker"])
    keys = [k for k in store.keys("posetrack:board:*") if k.endswith(b":mota:desc:json")]
    assert len(keys) == 1, keys
    stored_version, stored_body = store.hmget(keys[0], ["v", "b"])
    assert int(stored_version) == version
    time.sleep(BOUND)
    served = httpx.get(servers["c"] + BOARD, timeout=30).content
    assert served == stored_body
    assert response.json()["id"] in {row["submission_id"] for row in orjson.loads(served)["rows"]}


def test_serve_processes_runs_that_many_serving_processes(deployment):
    import os

    port = deployment["servers"]["c"].rsplit(":", 1)[1]
    roots = []
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode()
            with open(f"/proc/{entry}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        parent = int(stat[stat.rindex(")") + 2:].split()[1])
        if "server.cli serve" in cmd and f"--port {port}" in cmd:
            roots.append(int(entry))
        if "spawn_main" in cmd:
            children.setdefault(parent, []).append(int(entry))
    assert len(roots) == 1
    workers = children.get(roots[0], [])
    assert len(workers) == 2, workers
    # each serving process has its own intake process
    assert all(len(children.get(pid, [])) == 1 for pid in workers), {pid: children.get(pid) for pid in workers}
