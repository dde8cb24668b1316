"""Submission lifecycle without a running worker (queued work is drained by hand): cancellation,
idempotent claims and re-evaluation, the outbox and the stale-work sweep, chunked evaluation,
leaderboard ranking, CSV export, hiding."""

from __future__ import annotations

import csv
import io
from datetime import timedelta

import pytest
from conftest import data_path
from server_helpers import degraded_copy, drain, embedded_env, submit, zip_folder
from sqlalchemy import func, select, update

from server.models import Evaluation, OutboxMessage, ResultRow, utcnow
from server.services import evaluation, outbox


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


@pytest.fixture(scope="module")
def env(tmp_path_factory, basic):
    gts = [("life", "pose-tracking", "test", basic / "gt", "posetrack"),
           ("board", "pose-tracking", "test", basic / "gt", "posetrack"),
           ("board", "pose-estimation", "test", basic / "gt", "posetrack")]
    with embedded_env(tmp_path_factory.mktemp("life"), gts, start_worker=False, outbox_retry_seconds=0) as environment:
        yield environment


class Recorder:
    name = "recorder"

    def __init__(self, fail: bool = False):
        self.fail, self.sent = fail, []

    def publish(self, evaluation_id, delivery):
        if self.fail:
            raise ConnectionError("broker down")
        self.sent.append((evaluation_id, delivery))

    def ping(self):
        return "ok"


def auth(token):
    return {"Authorization": f"Bearer {token}"}


def new_submission(env, basic, challenge="life", task="pose-tracking", token=None, **form) -> int:
    response = submit(env.client, "", token or env.user_token, challenge, task, "test", zip_folder(basic / "pred"), **form)
    assert response.status_code == 202, response.text
    return response.json()["id"]


def evaluation_of(env, submission_id) -> Evaluation:
    with env.db.session() as session:
        return session.scalars(select(Evaluation).where(Evaluation.submission_id == submission_id)
                               .order_by(Evaluation.id.desc())).first()


def status(env, submission_id) -> str:
    return env.client.get(f"/api/v1/submissions/{submission_id}", headers=auth(env.admin_token)).json()["status"]


def test_new_submission_is_queued_with_a_published_outbox_message(env, basic):
    submission_id = new_submission(env, basic)
    assert status(env, submission_id) == "queued"
    with env.db.session() as session:
        message = session.scalars(select(OutboxMessage).join(Evaluation).where(Evaluation.submission_id == submission_id)).one()
        assert message.published_at is not None and message.attempts == 1
    assert drain(env)[-1] == "finished"
    assert status(env, submission_id) == "finished"


def test_cancelled_submission_is_never_evaluated(env, basic):
    submission_id = new_submission(env, basic)
    response = env.client.delete(f"/api/v1/submissions/{submission_id}", headers=auth(env.user_token))
    assert response.json() == {"id": submission_id, "status": "cancelled"}
    assert drain(env) == ["skipped"]
    assert status(env, submission_id) == "cancelled"
    assert evaluation_of(env, submission_id).results_json is None


def test_other_team_cannot_cancel(env, basic):
    submission_id = new_submission(env, basic)
    response = env.client.delete(f"/api/v1/submissions/{submission_id}", headers=auth(env.other_token))
    assert response.status_code == 403
    drain(env)


def test_cancel_while_running_discards_the_late_result(env, basic):
    submission_id = new_submission(env, basic)
    dispatcher = env.client.app.state.runtime.dispatcher
    evaluation_id, delivery = dispatcher.take()
    plan = evaluation.claim(env.db, env.settings, evaluation_id, delivery)
    assert status(env, submission_id) == "running"
    env.client.delete(f"/api/v1/submissions/{submission_id}", headers=auth(env.user_token))
    assert evaluation.record_success(env.db, plan, evaluation.evaluate_whole(plan)) is False
    assert status(env, submission_id) == "cancelled"


def test_claim_is_exclusive_until_the_lease_expires(env, basic):
    new_submission(env, basic)
    evaluation_id, delivery = env.client.app.state.runtime.dispatcher.take()
    first = evaluation.claim(env.db, env.settings, evaluation_id, delivery)
    assert first is not None
    assert evaluation.claim(env.db, env.settings, evaluation_id, "another-delivery") is None
    assert evaluation.claim(env.db, env.settings, evaluation_id, delivery) is not None  # redelivery of the same message
    with env.db.session() as session:
        session.execute(update(Evaluation).where(Evaluation.id == evaluation_id)
                        .values(lease_expires_at=utcnow() - timedelta(seconds=1)))
    taken_over = evaluation.claim(env.db, env.settings, evaluation_id, "another-delivery")
    assert taken_over is not None
    assert evaluation.record_success(env.db, first, evaluation.evaluate_whole(first)) is False
    assert evaluation.record_success(env.db, taken_over, evaluation.evaluate_whole(taken_over)) is True
    with env.db.session() as session:
        assert session.get(Evaluation, evaluation_id).attempts == 3


def test_sweep_requeues_running_work_whose_lease_expired(env, basic):
    submission_id = new_submission(env, basic)
    evaluation_id, delivery = env.client.app.state.runtime.dispatcher.take()
    evaluation.claim(env.db, env.settings, evaluation_id, delivery)  # the worker then "dies"
    with env.db.session() as session:
        session.execute(update(Evaluation).where(Evaluation.id == evaluation_id)
                        .values(lease_expires_at=utcnow() - timedelta(seconds=1)))
    recorder = Recorder()
    assert outbox.sweep(env.db, recorder, env.settings)["requeued"] == 1
    ((sent_id, new_delivery),) = [m for m in recorder.sent if m[0] == evaluation_id]
    assert new_delivery != delivery
    assert evaluation.run_in_process(env.db, env.settings, sent_id, new_delivery) == "finished"
    assert status(env, submission_id) == "finished"


def test_sweep_requeues_lost_running_work_once_although_its_message_is_old(env, basic):
    """The lease expired and the message went out longer than ``queued_republish_seconds`` ago:
    one sweep re-queues it with one new message, not also a second one as "lost queued work"
    (the cause of the (3, 2) == (2, 2) failure of the sweeper test with a slow worker start)."""
    new_submission(env, basic)
    evaluation_id, delivery = env.client.app.state.runtime.dispatcher.take()
    evaluation.claim(env.db, env.settings, evaluation_id, delivery)  # the worker then "dies"
    long_ago = utcnow() - timedelta(seconds=env.settings.queued_republish_seconds + 60)
    with env.db.session() as session:
        session.execute(update(Evaluation).where(Evaluation.id == evaluation_id)
                        .values(lease_expires_at=utcnow() - timedelta(seconds=1)))
        session.execute(update(OutboxMessage).where(OutboxMessage.evaluation_id == evaluation_id)
                        .values(published_at=long_ago))
    recorder = Recorder()
    outbox.sweep(env.db, recorder, env.settings)
    with env.db.read_session() as session:
        messages = session.scalars(select(OutboxMessage.id).where(OutboxMessage.evaluation_id == evaluation_id)).all()
    assert len(messages) == 2
    ((sent_id, new_delivery),) = [m for m in recorder.sent if m[0] == evaluation_id]
    assert new_delivery == f"outbox-{max(messages)}"
    assert evaluation.run_in_process(env.db, env.settings, sent_id, new_delivery) == "finished"
    with env.db.read_session() as session:
        assert session.get(Evaluation, evaluation_id).attempts == 2


def test_sweep_gives_up_after_three_lost_attempts(env, basic):
    submission_id = new_submission(env, basic)
    evaluation_id, _ = env.client.app.state.runtime.dispatcher.take()
    with env.db.session() as session:
        session.execute(update(Evaluation).where(Evaluation.id == evaluation_id).values(
            status="running", attempts=3, claimed_by="x", lease_expires_at=utcnow() - timedelta(seconds=1)))
    assert outbox.sweep(env.db, Recorder(), env.settings)["gave_up"] == 1
    body = env.client.get(f"/api/v1/submissions/{submission_id}", headers=auth(env.admin_token)).json()
    assert (body["status"], body["error"]) == ("failed", "gave up after 3 attempts (worker lost or timed out)")


def test_redelivery_after_three_claims_fails_the_submission_instead_of_looping(env, basic):
    submission_id = new_submission(env, basic)
    evaluation_id, delivery = env.client.app.state.runtime.dispatcher.take()
    for _ in range(3):  # e.g. the hard time limit killed the worker each time
        assert evaluation.claim(env.db, env.settings, evaluation_id, delivery) is not None
    assert evaluation.claim(env.db, env.settings, evaluation_id, delivery) is None
    body = env.client.get(f"/api/v1/submissions/{submission_id}", headers=auth(env.admin_token)).json()
    assert (body["status"], body["error"]) == ("failed", "gave up after 3 attempts (worker lost or timed out)")


def test_unpublished_outbox_message_is_sent_by_the_next_sweep(env, basic):
    runtime = env.client.app.state.runtime
    real = runtime.dispatcher
    failing = runtime.dispatcher = Recorder(fail=True)
    try:
        submission_id = new_submission(env, basic)
    finally:
        runtime.dispatcher = real
    # The publish runs after the commit in a background thread: wait for its attempt.
    from server.services import publisher

    assert publisher.wait_idle(failing, 30)
    with env.db.session() as session:
        message = session.scalars(select(OutboxMessage).join(Evaluation).where(Evaluation.submission_id == submission_id)).one()
        assert (message.published_at, message.last_error) == (None, "ConnectionError: broker down")
    recorder = Recorder()
    outbox.sweep(env.db, recorder, env.settings)
    assert (evaluation_of(env, submission_id).id, f"outbox-{message.id}") in recorder.sent


def test_reevaluation_is_a_no_op_unless_forced_and_never_duplicates_rows(env, basic):
    submission_id = new_submission(env, basic)
    drain(env)
    admin = auth(env.admin_token)
    response = env.client.post(f"/api/v1/admin/submissions/{submission_id}/reevaluate", headers=admin)
    assert response.json() == {"id": submission_id, "status": "finished", "queued": False}
    evaluation_id = evaluation_of(env, submission_id).id
    with env.db.session() as session:
        rows = session.scalar(select(func.count()).where(ResultRow.evaluation_id == evaluation_id))
    response = env.client.post(f"/api/v1/admin/submissions/{submission_id}/reevaluate?force=true", headers=admin)
    assert response.json()["queued"] is True
    assert drain(env) == ["finished"]
    with env.db.session() as session:
        assert session.scalar(select(func.count()).where(ResultRow.evaluation_id == evaluation_id)) == rows
        assert session.scalar(select(func.count()).select_from(Evaluation).where(Evaluation.submission_id == submission_id)) == 1


def test_chunked_evaluation_equals_the_single_process_result(env, basic):
    new_submission(env, basic)
    evaluation_id, delivery = env.client.app.state.runtime.dispatcher.take()
    plan = evaluation.claim(env.db, env.settings, evaluation_id, delivery)
    chunked_settings = env.settings.model_copy(update={"chord_min_sequences": 1, "chord_chunk_sequences": 2})
    chunks = evaluation.chunks_of(plan, chunked_settings)
    assert chunks == [["000100_mpii_test", "000101_mpii_test"], ["000102_mpii_test"]]
    merged = evaluation.finish_chunks(plan, [evaluation.evaluate_chunk(plan, c) for c in reversed(chunks)])
    assert merged == evaluation.evaluate_whole(plan)


def test_flattened_results_have_per_joint_rows_and_totals():
    rows = evaluation.flatten_results({"protocol": "posetrack", "pose_tracking": {
        "mota": {"nose": 50.0, "total": float("nan")}, "counts": {"nose": {"misses": 3}}}, "per_sequence": {"x": {}}})
    assert rows == [("pose_tracking.mota", "nose", 50.0), ("pose_tracking.mota", "total", None),
                    ("pose_tracking.counts.misses", "nose", 3.0)]


@pytest.fixture(scope="module")
def board(env, basic, tmp_path_factory):
    worse = degraded_copy(basic / "pred", tmp_path_factory.mktemp("worse"))
    ids = {}
    for name, folder in (("good", basic / "pred"), ("worse", worse)):
        response = submit(env.client, "", env.user_token, "board", "pose-tracking", "test", zip_folder(folder),
                          method_name=name, paper_url="https://example.org/paper")
        ids[name] = response.json()["id"]
    drain(env)
    return ids


def test_leaderboard_ranks_by_mota_descending_by_default(env, board):
    body = env.client.get("/api/v1/challenges/board/leaderboard?task=pose-tracking&split=test").json()
    assert [row["method_name"] for row in body["rows"]] == ["good", "worse"]
    assert [row["rank"] for row in body["rows"]] == [1, 2]
    assert body["sort"] == "mota:desc"
    good = body["rows"][0]
    assert (good["team"], good["is_baseline"], good["paper_url"]) == ("team-a", False, "https://example.org/paper")
    assert good["metrics"]["mota"] > body["rows"][1]["metrics"]["mota"]
    assert len(good["per_joint"]["mota"]) == 15


def test_leaderboard_sort_ascending(env, board):
    body = env.client.get("/api/v1/challenges/board/leaderboard?task=pose-tracking&split=test&sort=mota:asc").json()
    assert [row["method_name"] for row in body["rows"]] == ["worse", "good"]


def test_leaderboard_rejects_an_unknown_sort_metric(env, board):
    response = env.client.get("/api/v1/challenges/board/leaderboard?task=pose-tracking&split=test&sort=ap")
    assert response.status_code == 422
    assert response.json()["errors"][0]["path"] == "sort"


def test_leaderboard_csv_has_headline_and_per_joint_columns(env, board):
    response = env.client.get("/api/v1/challenges/board/leaderboard?task=pose-tracking&split=test&format=csv")
    assert response.headers["content-type"].startswith("text/csv")
    table = list(csv.DictReader(io.StringIO(response.text)))
    assert [row["method_name"] for row in table] == ["good", "worse"]
    assert {"rank", "team", "is_baseline", "mota", "motp", "precision", "recall", "mota.head_top"} <= set(table[0])


def test_hidden_submission_leaves_the_leaderboard(env, board):
    url = "/api/v1/challenges/board/leaderboard?task=pose-tracking&split=test"
    env.client.get(url)  # fill the cache
    env.client.post(f"/api/v1/admin/submissions/{board['worse']}/hide", headers=auth(env.admin_token), json={"hidden": True})
    assert [row["method_name"] for row in env.client.get(url).json()["rows"]] == ["good"]
    env.client.post(f"/api/v1/admin/submissions/{board['worse']}/hide", headers=auth(env.admin_token), json={"hidden": False})
    assert [row["method_name"] for row in env.client.get(url).json()["rows"]] == ["good", "worse"]


def test_a_soft_time_limit_raised_inside_an_import_is_reported_as_the_time_limit():
    from celery.exceptions import SoftTimeLimitExceeded

    from server.services.evaluation import failure_message

    try:
        try:
            raise SoftTimeLimitExceeded()
        except SoftTimeLimitExceeded as inner:
            raise ImportError("initialization failed") from inner
    except ImportError as exc:
        assert failure_message(exc) == "evaluation exceeded the soft time limit"
    assert failure_message(ValueError("x")) == "evaluation error: ValueError: x"
