"""More than one machine: the API and two Celery workers each with its own data directory, sharing
nothing but PostgreSQL, Redis and an S3-compatible store (moto's real S3 HTTP server,
tests/store_helpers.py). GT is loaded from an admin's directory that is deleted before anything
starts; an upload is evaluated end to end, whole and as a chord whose chunks run on both workers,
with the offline evaluator's numbers."""

from __future__ import annotations

import shutil

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    offline_results,
    run_cli,
    server_env,
    submit,
    wait_status,
    zip_folder,
)
from store_helpers import S3_ENV, moto_s3

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


@pytest.fixture(scope="module")
def two_sequences(tmp_path_factory, basic):
    root = tmp_path_factory.mktemp("two")
    for part in ("gt", "pred"):
        (root / part).mkdir()
        for path in sorted((basic / part).glob("*.json"))[:2]:
            shutil.copyfile(path, root / part / path.name)
    return root


@pytest.fixture(scope="module")
def hosts(tmp_path_factory, basic, two_sequences):
    root = tmp_path_factory.mktemp("hosts")
    dirs = {name: root / name for name in ("admin", "api", "worker1", "worker2")}
    with moto_s3() as s3, fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        def env_of(host: str) -> dict:
            env = server_env(dirs[host], database_url, broker, store=s3.url("bench"), s3_endpoint_url=s3.endpoint_url,
                             chord_min_sequences=3, chord_chunk_sequences=1, daily_quota=100, write_rate_per_minute=0)
            env.update(S3_ENV)
            return env

        admin = env_of("admin")
        assert run_cli(["migrate"], admin).returncode == 0
        created = run_cli(["create-user", "dana", "--team", "team-d"], admin)
        assert created.returncode == 0, created.stderr
        for challenge, gt in (("multi", basic / "gt"), ("small", two_sequences / "gt")):
            loaded = run_cli(["load-gt", "--challenge", challenge, "--task", "pose-tracking", "--split", "test", str(gt)],
                             admin)
            assert loaded.returncode == 0, loaded.stderr
        shutil.rmtree(dirs["admin"])  # nothing of the admin's machine is left to share
        with celery_worker(env_of("worker1"), root / "worker1.log"), celery_worker(env_of("worker2"), root / "worker2.log"), \
                api_server(env_of("api"), root / "api.log", embedded=False) as base, httpx.Client(timeout=30) as client:
            yield {"base": base, "client": client, "token": created.stdout.strip().splitlines()[-1], "dirs": dirs,
                   "env": env_of("api"), "s3": s3}


def chunks(env: dict, submission_id: int) -> tuple:
    """(chunks_total, chunks_done) of the submission's evaluation: (None, 0) when it ran as one
    task. (Read from the database: publishes carry ignore_result, so the result backend holds
    no return value of ``server.evaluate``.)"""
    from sqlalchemy import select

    from server.db import Database
    from server.models import Evaluation

    db = Database(env["POSETRACK_DATABASE_URL"])
    try:
        with db.read_session() as session:
            return tuple(session.execute(select(Evaluation.chunks_total, Evaluation.chunks_done)
                                         .where(Evaluation.submission_id == submission_id)).one())
    finally:
        db.dispose()


def _evaluate(hosts, challenge: str, pred) -> dict:
    response = submit(hosts["client"], hosts["base"], hosts["token"], challenge, "pose-tracking", "test", zip_folder(pred))
    assert response.status_code == 202, response.text
    body = wait_status(hosts["client"], hosts["base"], response.json()["id"], token=hosts["token"], timeout=120)
    assert (body["status"], body["error"]) == ("finished", None)
    return {"id": response.json()["id"], **body}


def test_the_admins_directory_is_gone_and_the_hosts_start_empty(hosts):
    assert not hosts["dirs"]["admin"].exists()
    for name in ("api", "worker1", "worker2"):  # the GT reaches each of them through the store only
        assert not any((hosts["dirs"][name] / "gt").glob("*/*.json")), name


def test_an_upload_is_evaluated_by_a_worker_of_another_machine(hosts, two_sequences, tmp_path):
    body = _evaluate(hosts, "small", two_sequences / "pred")
    expected = offline_results(two_sequences / "gt", two_sequences / "pred", "posetrack", "pose-tracking",
                               tmp_path / "r.json")
    assert body["results"] == expected
    assert chunks(hosts["env"], body["id"]) == (None, 0)  # one task
    fetched = [d for d in ("worker1", "worker2") if (hosts["dirs"][d] / "submissions").is_dir()
               and any((hosts["dirs"][d] / "submissions").iterdir())]
    assert fetched, "the worker that evaluated fetched the upload from the store into its own directory"
    for name in fetched:
        copies = list((hosts["dirs"][name] / "submissions").iterdir())
        assert sorted(p.name for p in copies[0].iterdir()) == sorted(p.name for p in (two_sequences / "pred").iterdir())


def test_a_chord_runs_its_chunks_on_machines_that_fetch_their_files(hosts, basic, tmp_path):
    body = _evaluate(hosts, "multi", basic / "pred")
    assert body["results"] == offline_results(basic / "gt", basic / "pred", "posetrack", "pose-tracking",
                                              tmp_path / "r.json")
    assert chunks(hosts["env"], body["id"]) == (3, 3)  # a chord of 3 chunks, all reported
    # A worker that ran a chunk fetched this GT and these predictions from the store into its own
    # directory. Which of the two ran the chunks is up to the broker, and the log is no witness
    # (its banner lists every task), so the witnesses are the fetched folders.
    gt_names = sorted(p.name for p in (basic / "gt").glob("*.json"))

    def folders(name: str, sub: str) -> list[list[str]]:
        top = hosts["dirs"][name] / sub
        return [sorted(p.name for p in d.iterdir()) for d in top.iterdir()
                if not d.name.startswith(".")] if top.is_dir() else []

    ran_chunks = [name for name in ("worker1", "worker2") if gt_names in folders(name, "gt")]
    assert ran_chunks, "no worker fetched the GT of the chord"
    for name in ran_chunks:  # ... and the predictions of the same sequences
        assert gt_names in folders(name, "submissions"), (name, folders(name, "submissions"))
