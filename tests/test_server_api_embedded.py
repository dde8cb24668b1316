"""REST API in embedded mode (SQLite + in-process worker thread): upload -> finished with the
offline evaluator's numbers, conformance, validation errors, auth, quotas, limits, GT access."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from conftest import data_path
from server_helpers import embedded_env, offline_results, submit, wait_status, zip_folder
from sqlalchemy import func, select

from server.models import ResultRow, Submission
from server.services import evaluation


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


@pytest.fixture(scope="module")
def env(tmp_path_factory, basic):
    gts = [
        ("conf", "pose-estimation", "test", basic / "gt", "poseval"),
        ("conf", "pose-tracking", "test", basic / "gt", "poseval"),
        ("synth", "pose-tracking", "val", basic / "gt", "posetrack"),
        ("synth", "pose-tracking", "test", basic / "gt", "posetrack"),
        ("quota", "pose-estimation", "test", basic / "gt", "posetrack"),
        ("limits", "pose-estimation", "test", basic / "gt", "posetrack"),
    ]
    with embedded_env(tmp_path_factory.mktemp("embedded"), gts, max_upload_bytes=2_000_000) as environment:
        yield environment


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def test_health_reports_database_and_embedded_broker(env):
    response = env.client.get("/health")
    assert response.status_code == 200
    assert response.json() == {"status": "ok", "database": "ok", "broker": "embedded"}


def test_challenges_list_their_tasks_and_splits(env):
    by_slug = {c["slug"]: c for c in env.client.get("/api/v1/challenges").json()}
    assert by_slug["synth"]["tasks"] == [{"task": "pose-tracking", "splits": ["test", "val"]}]
    assert by_slug["conf"]["tasks"] == [{"task": "pose-estimation", "splits": ["test"]},
                                        {"task": "pose-tracking", "splits": ["test"]}]


def test_openapi_is_served_at_docs(env):
    assert env.client.get("/docs").status_code == 200
    assert "/api/v1/submissions/{submission_id}" in env.client.get("/openapi.json").json()["paths"]


def test_upload_finishes_with_exactly_the_offline_evaluator_results(env, basic, tmp_path):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "test", zip_folder(basic / "pred", "pred/"))
    assert response.status_code == 202
    assert response.json()["status"] == "queued"
    body = wait_status(env.client, "", response.json()["id"], token=env.user_token)
    assert (body["status"], body["error"]) == ("finished", None)
    expected = offline_results(basic / "gt", basic / "pred", "posetrack", "pose-tracking", tmp_path / "r.json")
    assert body["results"] == expected


@pytest.mark.parametrize("task,metric,key", [
    ("pose-estimation", "ap", "ap"), ("pose-estimation", "precision", "ap_precision"),
    ("pose-estimation", "recall", "ap_recall"), ("pose-tracking", "mota", "mota"),
    ("pose-tracking", "motp", "motp_2017"), ("pose-tracking", "precision", "mot_precision"),
    ("pose-tracking", "recall", "mot_recall"),
])
def test_poseval_conformance_case_returns_its_expected_numbers(env, basic, task, metric, key):
    response = submit(env.client, "", env.user_token, "conf", task, "test", zip_folder(basic / "pred"))
    body = wait_status(env.client, "", response.json()["id"], token=env.user_token)
    expected = json.loads((basic / "expected.json").read_text())
    section = body["results"]["pose_estimation" if task == "pose-estimation" else "pose_tracking"][metric]
    got = [section[name] for name in expected["index_order"]]
    assert got == pytest.approx(expected["total"][key], abs=1e-6)


def test_single_json_upload_of_a_one_sequence_gt(env, tmp_path):
    tiny = data_path("poseval", "handcrafted_tiny")
    with env.db.session() as session:
        from server.services import catalog

        catalog.load_gt(session, env.settings, "tiny", "pose-tracking", "test", tiny / "gt", protocol="poseval")
    (pred_file,) = sorted((tiny / "pred").glob("*.json"))
    response = submit(env.client, "", env.user_token, "tiny", "pose-tracking", "test", pred_file.read_bytes(),
                      filename=pred_file.name)
    body = wait_status(env.client, "", response.json()["id"], token=env.user_token)
    expected = json.loads((tiny / "expected.json").read_text())
    assert body["results"]["pose_tracking"]["mota"]["total"] == pytest.approx(expected["total"]["mota"][-1], abs=1e-6)


def test_invalid_upload_returns_every_problem_and_queues_nothing(env, basic):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        bundle.write(basic / "pred" / "000100_mpii_test.json", "000100_mpii_test.json")
        bundle.writestr("000101_mpii_test.json", "{not json")
    with env.db.session() as session:
        before = session.query(Submission).count()
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "test", buffer.getvalue())
    assert response.status_code == 422
    errors = response.json()["errors"]
    files = sorted({e["file"] for e in errors})
    assert files == ["000101_mpii_test.json", "000102_mpii_test.json"]
    assert all(set(e) == {"file", "path", "found", "expected"} for e in errors)
    assert any(e["found"] == "no prediction file for this GT sequence" for e in errors)
    with env.db.session() as session:
        assert session.query(Submission).count() == before


def test_missing_method_name_is_a_422_naming_the_field(env, basic):
    response = env.client.post("/api/v1/challenges/synth/tasks/pose-tracking/splits/test/submissions",
                               headers=auth(env.user_token), files={"file": ("s.zip", zip_folder(basic / "pred"))})
    assert response.status_code == 422
    assert response.json()["errors"] == [{"file": "body", "path": "method_name", "found": "nothing", "expected": "Field required"}]


def test_bad_paper_url_is_rejected_in_the_method_card(env, basic):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "test", zip_folder(basic / "pred"),
                      paper_url="javascript:alert(1)")
    assert response.status_code == 422
    assert response.json()["errors"] == [{"file": "form", "path": "paper_url", "found": "'javascript:alert(1)'",
                                          "expected": "an http(s) URL or nothing"}]


def test_upload_without_token_is_401(env, basic):
    response = env.client.post("/api/v1/challenges/synth/tasks/pose-tracking/splits/test/submissions",
                               data={"method_name": "x"}, files={"file": ("s.zip", zip_folder(basic / "pred"))})
    assert response.status_code == 401
    assert response.json()["detail"] == "missing Authorization header; expected 'Bearer TOKEN'"


def test_upload_with_unknown_token_is_401(env, basic):
    response = submit(env.client, "", "pt_not-a-token", "synth", "pose-tracking", "test", zip_folder(basic / "pred"))
    assert response.status_code == 401
    assert response.json() == {"detail": "invalid or revoked token", "errors": []}


def test_unknown_split_is_404(env, basic):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "train", zip_folder(basic / "pred"))
    assert response.status_code == 404
    assert response.json()["detail"] == "no split synth/pose-tracking/train"


def test_declared_body_over_the_limit_is_413(env):
    response = submit(env.client, "", env.user_token, "limits", "pose-estimation", "test", b"0" * 2_200_000)
    assert response.status_code == 413


def test_upload_stream_over_the_limit_is_cut_off_as_too_large(env, tmp_path):
    from server import storage
    from server.services.errors import TooLarge

    with pytest.raises(TooLarge):
        storage.save_stream(io.BytesIO(b"x" * 2_000_001), tmp_path / "u", env.settings.max_upload_bytes)


def test_over_quota_is_429_and_failed_submissions_do_not_count(env, basic):
    admin = auth(env.admin_token)
    response = env.client.put("/api/v1/admin/teams/team-b/quota", headers=admin,
                              json={"challenge": "quota", "task": "pose-estimation", "split": "test", "daily": 1, "total": 5})
    assert response.json() == {"team": "team-b", "daily_limit": 1, "total_limit": 5, "used_daily": 0, "used_total": 0}
    payload = zip_folder(basic / "pred")
    first = submit(env.client, "", env.other_token, "quota", "pose-estimation", "test", payload)
    assert first.status_code == 202
    wait_status(env.client, "", first.json()["id"], token=env.other_token)
    second = submit(env.client, "", env.other_token, "quota", "pose-estimation", "test", payload)
    assert second.status_code == 429
    assert second.json()["detail"] == "daily quota reached (1/1 in the last 24 h)"
    with env.db.session() as session:  # the first one failed after all: it no longer counts
        session.get(Submission, first.json()["id"]).status = "failed"
    third = submit(env.client, "", env.other_token, "quota", "pose-estimation", "test", payload)
    assert third.status_code == 202


def test_quota_override_is_audited(env):
    env.client.put("/api/v1/admin/teams/team-a/quota", headers=auth(env.admin_token),
                   json={"challenge": "limits", "task": "pose-estimation", "split": "test", "daily": 7, "total": 9})
    entries = env.client.get("/api/v1/admin/audit", headers=auth(env.admin_token)).json()
    assert any(e["action"] == "quota.override" and e["detail"] == {"daily": 7, "total": 9} for e in entries)


def test_admin_routes_need_an_admin(env):
    response = env.client.get("/api/v1/admin/audit", headers=auth(env.user_token))
    assert response.status_code == 403
    assert response.json() == {"detail": "admin privileges required", "errors": []}


def test_val_gt_is_downloadable(env, basic):
    response = env.client.get("/api/v1/challenges/synth/tasks/pose-tracking/splits/val/gt")
    assert response.status_code == 200
    names = zipfile.ZipFile(io.BytesIO(response.content)).namelist()
    assert names == ["000100_mpii_test.json", "000101_mpii_test.json", "000102_mpii_test.json"]


def test_test_gt_is_never_served(env):
    response = env.client.get("/api/v1/challenges/synth/tasks/pose-tracking/splits/test/gt",
                              headers=auth(env.admin_token))
    assert response.status_code == 403
    assert response.json()["detail"] == "ground truth of synth/pose-tracking/test is withheld"


def test_private_submission_is_hidden_from_other_teams(env, basic):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "val", zip_folder(basic / "pred"),
                      public="false")
    submission_id = response.json()["id"]
    wait_status(env.client, "", submission_id, token=env.user_token)
    assert env.client.get(f"/api/v1/submissions/{submission_id}", headers=auth(env.other_token)).status_code == 404
    assert env.client.get(f"/api/v1/submissions/{submission_id}").status_code == 404
    board = env.client.get("/api/v1/challenges/synth/leaderboard?task=pose-tracking&split=val").json()
    assert submission_id not in [row["submission_id"] for row in board["rows"]]


def test_finished_submission_cannot_be_cancelled(env, basic):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "val", zip_folder(basic / "pred"))
    submission_id = response.json()["id"]
    wait_status(env.client, "", submission_id, token=env.user_token)
    response = env.client.delete(f"/api/v1/submissions/{submission_id}", headers=auth(env.user_token))
    assert response.status_code == 409


def test_redelivered_finished_evaluation_is_skipped_and_writes_no_second_result(env, basic):
    response = submit(env.client, "", env.user_token, "synth", "pose-tracking", "val", zip_folder(basic / "pred"))
    submission_id = response.json()["id"]
    wait_status(env.client, "", submission_id, token=env.user_token)
    with env.db.session() as session:
        submission = session.get(Submission, submission_id)
        evaluation_id = submission.current_evaluation_id
        rows_before = session.scalar(select(func.count()).where(ResultRow.evaluation_id == evaluation_id))
    assert evaluation.run_in_process(env.db, env.settings, evaluation_id, "outbox-1") == "skipped"
    with env.db.session() as session:
        rows_after = session.scalar(select(func.count()).where(ResultRow.evaluation_id == evaluation_id))
    assert rows_before == rows_after > 0


def test_write_rate_limit_is_429(tmp_path, basic):
    with embedded_env(tmp_path / "rate", [("r", "pose-estimation", "test", basic / "gt", "posetrack")],
                      start_worker=False, write_rate_per_minute=2) as limited:
        codes = [submit(limited.client, "", limited.user_token, "r", "pose-estimation", "test", b"{}", filename="x.json").status_code
                 for _ in range(3)]
    assert codes == [422, 422, 429]


def no_recheck_running(cache, timeout: float = 10.0) -> None:
    """Wait for the background re-checks earlier reads started (a read past the TTL starts one;
    on a busy machine it may still run when the next step patches the render)."""
    import time

    deadline = time.monotonic() + timeout
    while cache._refreshing:
        assert time.monotonic() < deadline, "a background re-check did not finish"
        time.sleep(0.01)


def test_a_slow_leaderboard_recheck_serves_the_previous_body_and_refreshes_in_the_background(env, monkeypatch):
    """After the TTL a board is re-checked on the board pool, never on the event loop, and a
    reader does not wait for it: within the staleness bound it gets the previous body at once
    (stale-while-revalidate), and the re-check it started finishes in the background."""
    import threading
    import time

    from server.services import leaderboard

    url = "/api/v1/challenges/synth/leaderboard?task=pose-tracking&split=val"
    first = env.client.get(url)
    assert first.status_code == 200
    cache = env.client.app.state.runtime.leaderboards
    release = threading.Event()
    original = leaderboard.LeaderboardCache.checked_render

    def slow_render(self, *args, **kwargs):
        rechecks.append(1)
        release.wait(10)
        return original(self, *args, **kwargs)

    rechecks = []
    no_recheck_running(cache)
    monkeypatch.setattr(leaderboard.LeaderboardCache, "checked_render", slow_render)
    monkeypatch.setattr(cache, "ttl", 0.0)  # every request is past the TTL
    try:
        start = time.monotonic()
        stale = env.client.get(url)
        waited = time.monotonic() - start
        assert stale.status_code == 200 and stale.content == first.content
        assert waited < 2.0, waited  # not for the re-check, held for 10 s
        assert cache._refreshing  # which this read started; it runs on the board pool, soon:
        deadline = time.monotonic() + 10
        while not rechecks:
            assert time.monotonic() < deadline, "the re-check did not start"
            time.sleep(0.01)
        assert rechecks == [1]
        # nor for a part of it: 20 more reads while it is held (readers used to wait 50 ms each)
        start = time.monotonic()
        assert all(env.client.get(url).content == first.content for _ in range(20))
        assert time.monotonic() - start < 0.9 and rechecks == [1]
    finally:
        release.set()
    deadline = time.monotonic() + 5
    while cache._refreshing and time.monotonic() < deadline:  # the background refresh completes
        time.sleep(0.01)
    assert not cache._refreshing


def test_a_body_older_than_the_staleness_bound_is_never_served(env, monkeypatch):
    """Past LEADERBOARD_STALE_SECONDS a reader waits for the re-check instead of getting the
    previous body: the bound that makes another process's change visible everywhere."""
    import threading

    from server.services import leaderboard

    url = "/api/v1/challenges/synth/leaderboard?task=pose-tracking&split=val"
    first = env.client.get(url)
    assert first.status_code == 200
    cache = env.client.app.state.runtime.leaderboards
    release, entered = threading.Event(), threading.Event()
    original = leaderboard.LeaderboardCache.checked_render

    def held_render(self, *args, **kwargs):
        entered.set()
        release.wait(10)
        return original(self, *args, **kwargs)

    no_recheck_running(cache)
    monkeypatch.setattr(leaderboard.LeaderboardCache, "checked_render", held_render)
    monkeypatch.setattr(cache, "ttl", 0.0)
    monkeypatch.setattr(cache, "stale", 0.0)  # every cached body is past the bound
    answers = []
    reader = threading.Thread(target=lambda: answers.append(env.client.get(url)))
    reader.start()
    try:
        assert entered.wait(10)
        reader.join(0.5)
        assert reader.is_alive() and not answers  # still waiting for the re-check: no stale body
    finally:
        release.set()
    reader.join(10)
    assert answers[0].status_code == 200 and answers[0].content == first.content
