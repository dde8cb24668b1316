"""Automatic rescoring in the embedded mode (SQLite, in-process worker): a GT reload rescores
every finished submission exactly once, oldest first, keeps the previous result on the board
until the new one is recorded and in the history afterwards; uploads overtake the rescore;
pause/resume from the API and the CLI; a newer evaluator version rescores at worker start."""

from __future__ import annotations

import shutil
import time

import pytest
from conftest import data_path
from server_helpers import embedded_env, offline_results, run_cli, server_env, submit, zip_folder

CHALLENGE = "resc"


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """GT v1 (three sequences of ``basic``), GT v2 (its first two: changed files) and three
    prediction folders of different quality."""
    basic = data_path("poseval", "basic")
    root = tmp_path_factory.mktemp("rescore")
    names = sorted(p.name for p in (basic / "gt").glob("*.json"))
    for target, keep in (("gt1", names), ("gt2", names[:2])):
        (root / target).mkdir()
        for name in keep:
            shutil.copyfile(basic / "gt" / name, root / target / name)
    (root / "pred_basic").mkdir()
    for name in names:
        shutil.copyfile(basic / "pred" / name, root / "pred_basic" / name)
    shutil.copytree(root / "gt1", root / "pred_perfect")
    import orjson

    (root / "pred_half").mkdir()
    for name in names:
        doc = orjson.loads((basic / "pred" / name).read_bytes())
        doc["annotations"] = doc["annotations"][::2]
        (root / "pred_half" / name).write_bytes(orjson.dumps(doc))
    return root


def _upload(env, folder, method):
    response = submit(env.client, "", env.user_token, CHALLENGE, "pose-tracking", "test", zip_folder(folder),
                      method_name=method)
    assert response.status_code == 202, response.text
    return response.json()["id"]


def _run_everything(env) -> list[tuple[int, bool]]:
    """Worker loop by hand: feed the rescore, run what is queued, until nothing is left; returns
    (submission id, is rescore) in the order evaluated."""
    from server.models import Evaluation
    from server.services.evaluation import rescore, run_in_process

    dispatcher = env.client.app.state.runtime.dispatcher
    order = []
    while True:
        rescore.feed(env.db, dispatcher)
        if dispatcher.queue.empty():
            return order
        evaluation_id, delivery = dispatcher.take()
        with env.db.read_session() as session:
            row = session.get(Evaluation, evaluation_id)
            order.append((row.submission_id, row.is_rescore))
        assert run_in_process(env.db, env.settings, evaluation_id, delivery) == "finished"


def _load_gt(env, folder):
    from server.services import catalog

    with env.db.session() as session:
        catalog.load_gt(session, env.settings, CHALLENGE, "pose-tracking", "test", folder)


def _evaluations(env, submission_id):
    from sqlalchemy import select

    from server.models import Evaluation, GtVersion

    with env.db.read_session() as session:
        return session.execute(select(Evaluation.status, Evaluation.is_rescore, GtVersion.content_hash,
                                      Evaluation.evaluator_version, Evaluation.results_json)
                               .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
                               .where(Evaluation.submission_id == submission_id).order_by(Evaluation.id)).all()


def _board(env) -> dict[int, dict]:
    rows = env.client.get(f"/api/v1/challenges/{CHALLENGE}/leaderboard?task=pose-tracking&split=test").json()
    rows = rows["rows"] if isinstance(rows, dict) else rows
    return {row["submission_id"]: row for row in rows}


def test_a_gt_reload_rescores_every_submission_once_oldest_first_with_history(tmp_path, folders):
    from server.services.evaluation import rescore

    gts = [(CHALLENGE, "pose-tracking", "test", folders / "gt1", "posetrack")]
    with embedded_env(tmp_path / "data", gts, start_worker=False) as env:
        ids = [_upload(env, folders / f"pred_{name}", name) for name in ("basic", "perfect", "half")]
        assert _run_everything(env) == [(i, False) for i in ids]
        before = _board(env)
        first_gt = before[ids[0]]["gt_version"]
        assert {row["evaluator_version"] for row in before.values()} == {rescore.queueing.EVALUATOR_VERSION}

        _load_gt(env, folders / "gt2")
        assert rescore.progress(env.db)["total"]["pending"] == 3
        # Until a rescore is recorded the board shows the previous result, with its GT version.
        assert _board(env) == before

        assert _run_everything(env) == [(i, True) for i in ids]  # oldest first, each once
        after = _board(env)
        assert {row["gt_version"] for row in after.values()} != {first_gt}
        for submission_id, folder in zip(ids, ("basic", "perfect", "half")):
            evaluations = _evaluations(env, submission_id)
            assert [(e.status, e.is_rescore) for e in evaluations] == [("finished", False), ("finished", True)]
            assert evaluations[0].content_hash[:12] == first_gt
            assert evaluations[1].content_hash[:12] == after[submission_id]["gt_version"]
            import orjson

            expected = offline_results(folders / "gt2", folders / f"pred_{folder}", "posetrack", "pose-tracking",
                                       tmp_path / f"{folder}.json")
            assert env.client.get(f"/api/v1/submissions/{submission_id}",
                                  headers={"Authorization": f"Bearer {env.user_token}"}).json()["results"] == expected
            assert orjson.loads(evaluations[1].results_json) == expected
            history = env.client.get(f"/api/v1/admin/submissions/{submission_id}/evaluations",
                                     headers={"Authorization": f"Bearer {env.admin_token}"}).json()
            assert [(h["shown"], h["gt_version"], h["gt_current"]) for h in history] == [
                (True, after[submission_id]["gt_version"], True), (False, first_gt, False)]
        progress = env.client.get("/api/v1/admin/rescore", headers={"Authorization": f"Bearer {env.admin_token}"}).json()
        assert progress["done"] and progress["total"]["finished"] == 3 and progress["splits"][0]["finished"] == 3

        _load_gt(env, folders / "gt2")  # the same files again: nothing is stale
        assert rescore.progress(env.db)["total"]["pending"] == 0 and _run_everything(env) == []
        assert env.client.get("/api/v1/admin/rescore", headers={"Authorization": f"Bearer {env.user_token}"}
                              ).status_code == 403


def test_uploads_overtake_the_rescore_and_pause_holds_it(tmp_path, folders):
    from server.services.evaluation import rescore

    gts = [(CHALLENGE, "pose-tracking", "test", folders / "gt1", "posetrack")]
    admin = None
    with embedded_env(tmp_path / "data", gts, start_worker=False) as env:
        admin = {"Authorization": f"Bearer {env.admin_token}"}
        dispatcher = env.client.app.state.runtime.dispatcher
        old = [_upload(env, folders / f"pred_{name}", name) for name in ("basic", "perfect", "half")]
        _run_everything(env)
        _load_gt(env, folders / "gt2")
        assert env.client.post("/api/v1/admin/rescore/pause", headers=admin).json()["paused"] is True
        assert rescore.feed(env.db, dispatcher) == 0 and dispatcher.queue.empty()  # paused: nothing goes out
        resumed = env.client.post("/api/v1/admin/rescore/resume", headers=admin).json()
        assert resumed["paused"] is False and resumed["total"]["queued"] == 1  # one in flight at a time
        new = _upload(env, folders / "pred_basic", "new upload")
        assert rescore.feed(env.db, dispatcher) == 0  # an upload waits: no further rescore goes out
        order = _run_everything(env)
        # The rescore already queued runs first, then the upload, then the remaining rescores.
        assert order == [(old[0], True), (new, False), (old[1], True), (old[2], True)]
        assert [e.status for e in _evaluations(env, new)] == ["finished"]

    # The CLI sees the same state (the embedded database in the data dir).
    env_vars = server_env(tmp_path / "data")
    done = run_cli(["rescore", "--embedded", "--pause"], env_vars)
    assert done.returncode == 0, done.stderr
    assert "paused" in done.stdout and "3 finished" in done.stdout
    done = run_cli(["rescore", "--embedded", "--status", "--json"], env_vars)
    assert '"paused": true' in done.stdout
    done = run_cli(["rescore", "--embedded", "--resume"], env_vars)
    assert done.returncode == 0 and "done" in done.stdout and f"{CHALLENGE}/pose-tracking/test: 3 finished" in done.stdout


def test_a_worker_with_a_newer_evaluator_rescores_at_start(tmp_path, folders, monkeypatch):
    from server.services.evaluation import queueing, rescore
    from server.worker.embedded import EmbeddedWorker

    gts = [(CHALLENGE, "pose-tracking", "test", folders / "gt1", "posetrack")]
    with embedded_env(tmp_path / "data", gts, start_worker=False) as env:
        ids = [_upload(env, folders / f"pred_{name}", name) for name in ("basic", "perfect")]
        _run_everything(env)
        original = queueing.EVALUATOR_VERSION
        major, minor, _ = (int(p) for p in original.split("."))
        monkeypatch.setattr(queueing, "EVALUATOR_VERSION", f"{major}.{minor}.99")  # a patch: no rescore
        assert rescore.plan_all(env.db) == 0
        newer = f"{major}.{minor + 1}.0"
        monkeypatch.setattr(queueing, "EVALUATOR_VERSION", newer)
        worker = EmbeddedWorker(env.db, env.settings, env.client.app.state.runtime.dispatcher).start()
        try:
            deadline = time.monotonic() + 60
            while not all(row["evaluator_version"] == newer for row in _board(env).values()):
                assert time.monotonic() < deadline, _board(env)
                time.sleep(0.05)
        finally:
            worker.stop()
        for submission_id in ids:
            assert [(e.status, e.evaluator_version) for e in _evaluations(env, submission_id)] == [
                ("finished", original), ("finished", newer)]
        assert rescore.plan_all(env.db) == 0

