"""The chord path at 10x PoseTrack-val: 1,700 sequences (tests/scale_builders.py) uploaded through
``posetrack-server serve`` and evaluated by a real Celery worker as a chord over chunks with the
default thresholds (``chord_min_sequences``, ``chord_chunk_sequences``); the result must equal the
single-task result (``evaluate_whole``, what a submission below the threshold gets) exactly, per
sequence included."""

from __future__ import annotations

import math
from pathlib import Path

import httpx
import pytest
from scale_builders import write_scaled_set
from server_helpers import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    normalised,
    run_cli_here,
    server_env,
    submit,
    wait_status,
    zip_folder,
)
from sqlalchemy import select

from server.settings import Settings

# 54-80 s on the shared 2-core machine (155 s before the chunk statistics were packed, at load ~10):
# the set is written in 4 s, the rest is loading the GT, validating the upload, the chord and the
# single-task reference evaluation.
pytestmark = [pytest.mark.services, pytest.mark.slow]

SEQUENCES = 1700  # PoseTrack val has 170


@pytest.fixture(scope="module")
def scaled(tmp_path_factory):
    return write_scaled_set(tmp_path_factory.mktemp("scaled"), SEQUENCES)


def _evaluation(env: dict, submission_id: int):
    from server.db import Database
    from server.models import Evaluation

    db = Database(env["POSETRACK_DATABASE_URL"])
    try:
        with db.read_session() as session:
            return session.execute(select(Evaluation.chunks_total, Evaluation.chunks_done)
                                   .where(Evaluation.submission_id == submission_id)).one()
    finally:
        db.dispose()


def test_a_chord_over_1700_sequences_equals_the_single_task_result(scaled, tmp_path):
    from server.services.evaluation import Plan, evaluate_whole

    gt, pred = scaled
    defaults = Settings()
    assert defaults.chord_min_sequences <= SEQUENCES  # the default configuration takes the chord path
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(tmp_path / "data", database_url, broker, write_rate_per_minute=0)
        assert run_cli_here(["migrate"], env).returncode == 0
        created = run_cli_here(["create-user", "erin", "--team", "team-e"], env)
        assert created.returncode == 0, created.stderr
        loaded = run_cli_here(["load-gt", "--challenge", "scale", "--task", "pose-tracking", "--split", "val", str(gt)],
                              env)
        assert loaded.returncode == 0, loaded.stderr
        token = created.stdout.strip().splitlines()[-1]
        with celery_worker(env, tmp_path / "worker.log", concurrency=2), \
                api_server(env, tmp_path / "api.log", embedded=False) as base, httpx.Client(timeout=300) as client:
            response = submit(client, base, token, "scale", "pose-tracking", "val", zip_folder(pred))
            assert response.status_code == 202, response.text
            body = wait_status(client, base, response.json()["id"], token=token, timeout=600)
            assert (body["status"], body["error"]) == ("finished", None)
            chunks = math.ceil(SEQUENCES / defaults.chord_chunk_sequences)
            assert tuple(_evaluation(env, response.json()["id"])) == (chunks, chunks)
    single = evaluate_whole(Plan(0, 0, "single", Path(gt), Path(pred), "posetrack", "pose-tracking", SEQUENCES))
    assert len(body["results"]["per_sequence"]) == SEQUENCES
    assert body["results"] == normalised(single)
