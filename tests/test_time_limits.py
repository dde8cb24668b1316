"""Time limits: soft < hard < visibility timeout is checked at start-up with a clear error (the
hard limit was ignored unless it exceeded the soft one: soft 100 / hard 3 ran 7 s and finished),
and with a real Celery worker the hard limit kills a task that ignores the soft one and fails
its submission at once."""

from __future__ import annotations

import sys
import time

import pytest
from conftest import data_path
from server_helpers import (
    REPO_ROOT,
    Process,
    fresh_postgres_database,
    fresh_redis_db,
    prepare_database,
    run_cli,
    server_env,
    zip_folder,
)
from sqlalchemy import select

from server.models import Evaluation, OutboxMessage, Submission

BASIC = data_path("poseval", "basic")


@pytest.mark.parametrize("soft, hard, visible, words", [
    (100, 3, 3600, "SOFT_TIME_LIMIT (100 s) is not below POSETRACK_TASK_HARD_TIME_LIMIT (3 s)"),
    (4, 3, 3600, "SOFT_TIME_LIMIT (4 s) is not below"),
    (3, 3, 3600, "SOFT_TIME_LIMIT (3 s) is not below"),
    (10, 3600, 3600, "HARD_TIME_LIMIT (3600 s) is not below POSETRACK_BROKER_VISIBILITY_TIMEOUT (3600 s)"),
    (0, -1, 3600, "HARD_TIME_LIMIT is -1"),
])
def test_limits_out_of_order_are_refused_with_a_clear_error(soft, hard, visible, words, monkeypatch):
    from server.settings import SettingsError, get_settings

    for name, value in (("SOFT_TIME_LIMIT", soft), ("HARD_TIME_LIMIT", hard)):
        monkeypatch.setenv(f"POSETRACK_TASK_{name}", str(value))
    monkeypatch.setenv("POSETRACK_BROKER_VISIBILITY_TIMEOUT", str(visible))
    with pytest.raises(SettingsError, match="invalid settings") as raised:
        get_settings()
    assert words in str(raised.value)


def test_the_cli_refuses_to_start_a_worker_with_limits_out_of_order(tmp_path):
    done = run_cli(["worker"], server_env(tmp_path, task_soft_time_limit=100, task_hard_time_limit=3), timeout=60)
    assert done.returncode == 2
    assert "SOFT_TIME_LIMIT (100 s) is not below POSETRACK_TASK_HARD_TIME_LIMIT (3 s)" in done.stderr
    assert "Traceback" not in done.stderr


def test_no_soft_limit_and_defaults_are_valid():
    from server.settings import Settings

    assert Settings(task_soft_time_limit=0, task_hard_time_limit=0.3).task_soft_time_limit == 0
    defaults = Settings()
    assert defaults.task_soft_time_limit < defaults.task_hard_time_limit < defaults.broker_visibility_timeout


@pytest.mark.services
def test_the_hard_limit_kills_a_task_that_ignores_the_soft_one(tmp_path):
    from server.services import accounts, catalog, submissions
    from server.settings import Settings
    from server.worker.celery_app import make_celery
    from server.worker.embedded import EmbeddedDispatcher

    limits = dict(task_soft_time_limit=1, task_hard_time_limit=3, broker_visibility_timeout=60)
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        settings = Settings(database_url=database_url, broker_url=broker, data_dir=tmp_path, daily_quota=5,
                            total_quota=5, write_rate_per_minute=0, **limits)
        db, _admin, token, _ = prepare_database(settings, [("t", "pose-tracking", "test", BASIC / "gt", "posetrack")])
        with db.session() as session:
            caller = accounts.authenticate(session, f"Bearer {token}")
            ref = catalog.find_split(session, "t", "pose-tracking", "test")
        import io

        # An in-memory dispatcher: nothing reaches Redis but the stubborn task sent below.
        submission_id = submissions.create_submission(db, settings, EmbeddedDispatcher(), caller, ref,
                                                      io.BytesIO(zip_folder(BASIC / "pred")), "s.zip",
                                                      submissions.MethodCard("stubborn"))
        with db.read_session() as session:
            evaluation_id, message_id = session.execute(
                select(Evaluation.id, OutboxMessage.id).join(OutboxMessage, OutboxMessage.evaluation_id == Evaluation.id)
                .where(Evaluation.submission_id == submission_id)).one()
        make_celery(settings).send_task("tests.stubborn_evaluate", args=[evaluation_id, 30],
                                        task_id=f"outbox-{message_id}", ignore_result=True)
        env = server_env(tmp_path, database_url, broker, **limits)
        env["PYTHONPATH"] = str(REPO_ROOT / "tests")
        worker = Process([sys.executable, "-m", "celery", "-A", "server.worker.celery_app", "worker", "--loglevel=info",
                          "--concurrency=1", "-Q", "posetrack", "-I", "celery_stubborn", "--without-gossip",
                          "--without-mingle", "--without-heartbeat"], env, tmp_path / "worker.log")
        try:
            worker.wait_for_log("ready.", timeout=60)
            deadline = time.monotonic() + 60
            while True:
                with db.read_session() as session:
                    status, error, started, finished = session.execute(
                        select(Submission.status, Submission.error, Evaluation.started_at, Evaluation.finished_at)
                        .join(Evaluation, Evaluation.submission_id == Submission.id)
                        .where(Submission.id == submission_id)).one()
                if status == "failed" or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            log = worker.log()
        finally:
            worker.stop()
        db.dispose()
    assert (status, error) == ("failed", "evaluation exceeded the hard time limit of 3 s"), log[-3000:]
    assert "ignoring the soft time limit" in log and "ran to the end" not in log
    assert "Hard time limit (3" in log
    ran = (finished - started).total_seconds()
    # Killed at the hard limit (3 s after the task started; the claim may come late in those 3 s on a
    # loaded machine), not after the task's own 30 s.
    assert 0 < ran < 10, ran
    print(f"stubborn task: soft 1 s ignored, killed at the hard limit, failed {ran:.2f} s after its claim")
