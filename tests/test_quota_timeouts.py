"""Time-outs count against the quota (a team with quota 2/2 used to get 6 uploads through by
timing them out: each time-out was refunded); failures of the server's making are refunded."""

from __future__ import annotations

from conftest import data_path
from server_helpers import embedded_env, submit, zip_folder
from sqlalchemy import select

from server.models import Evaluation, OutboxMessage
from server.services import evaluation, quotas

BASIC = data_path("poseval", "basic")
QUOTA = "/api/v1/challenges/q/tasks/pose-tracking/splits/test/quota"


def _fail(env, submission_id: int, message: str) -> None:
    """Claim the submission's evaluation as a worker would, then fail it with ``message``."""
    with env.db.read_session() as session:
        evaluation_id, message_id = session.execute(
            select(Evaluation.id, OutboxMessage.id).join(OutboxMessage, OutboxMessage.evaluation_id == Evaluation.id)
            .where(Evaluation.submission_id == submission_id)).one()
    delivery = f"outbox-{message_id}"
    assert evaluation.claim(env.db, env.settings, evaluation_id, delivery) is not None
    assert evaluation.record_timeout(env.db, evaluation_id, delivery, message)


class SoftTimeLimitExceeded(Exception):
    """Named like celery's: failure_message recognises it by name."""


def test_time_outs_use_quota_and_other_failures_are_refunded(tmp_path):
    with embedded_env(tmp_path, [("q", "pose-tracking", "test", BASIC / "gt", "posetrack")], start_worker=False,
                      daily_quota=2, total_quota=2) as env:
        auth = {"Authorization": f"Bearer {env.user_token}"}
        payload = zip_folder(BASIC / "pred")
        messages = ["evaluation exceeded the hard time limit of 3 s",
                    evaluation.failure_message(SoftTimeLimitExceeded()),
                    "an evaluation chunk exceeded the hard time limit of 0.5 s"]
        first = submit(env.client, "", env.user_token, "q", "pose-tracking", "test", payload).json()["id"]
        _fail(env, first, messages[0])
        second = submit(env.client, "", env.user_token, "q", "pose-tracking", "test", payload).json()["id"]
        _fail(env, second, messages[1])
        assert env.client.get(QUOTA, headers=auth).json()["used_total"] == 2
        refused = submit(env.client, "", env.user_token, "q", "pose-tracking", "test", payload)
        assert refused.status_code == 429 and "quota reached (2/2" in refused.json()["detail"]

        # A failure of the server's making (here: an evaluator error) gives the slot back.
        with env.db.session() as session:
            quotas.set_override(session, None, _team_id(env), _split_id(env), 3, 3)
        third = submit(env.client, "", env.user_token, "q", "pose-tracking", "test", payload).json()["id"]
        _fail(env, third, "evaluation error: RuntimeError: worker bug")
        assert env.client.get(QUOTA, headers=auth).json()["used_total"] == 2
    import fnmatch

    # The LIKE pattern matches each real time-out message (SQL's % as fnmatch's *).
    assert all(fnmatch.fnmatch(m, quotas.TIMED_OUT.replace("%", "*")) for m in messages)


def _team_id(env) -> int:
    from server.models import Team

    with env.db.read_session() as session:
        return session.scalar(select(Team.id).where(Team.name == "team-a"))


def _split_id(env) -> int:
    from server.services import catalog

    with env.db.read_session() as session:
        return catalog.find_split(session, "q", "pose-tracking", "test").split_id
