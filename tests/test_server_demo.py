"""The demo: synthetic benchmark loaded as ``posetrack-synth``, baselines submitted through the
queue as reference submissions of team ``baselines`` (here only the fast ``argmax`` 2D baseline,
plus the 3D tasks' ``lift3d`` and ``hand25d``)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.demo import CHALLENGE, run_demo
from server.settings import Settings


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    import baselines.runner

    patch = pytest.MonkeyPatch()
    patch.setattr(baselines.runner, "BASELINE_NAMES", ("argmax",))
    settings = Settings(embedded=True, data_dir=tmp_path_factory.mktemp("demo"), sweep_interval_seconds=3600)
    try:
        outcome = run_demo(settings, serve=False)
    finally:
        patch.undo()
    return settings, outcome


def test_demo_evaluates_every_baseline_submission(demo):
    _, outcome = demo
    # argmax on the pose-estimation and pose-tracking test splits, lift3d on body-3d, hand25d on hand-3d
    assert len(outcome["statuses"]) == 4
    assert set(outcome["statuses"].values()) == {"finished"}


def test_demo_challenge_has_val_and_test_for_both_tasks(demo):
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        challenges = {c["slug"]: c for c in client.get("/api/v1/challenges").json()}
    assert challenges[CHALLENGE]["tasks"] == [{"task": "body-3d", "splits": ["test", "val"]},
                                               {"task": "hand-3d", "splits": ["test", "val"]},
                                               {"task": "pose-estimation", "splits": ["test", "val"]},
                                               {"task": "pose-tracking", "splits": ["test", "val"]}]


def test_demo_leaderboard_lists_the_baseline_with_its_badge(demo):
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        rows = client.get(f"/api/v1/challenges/{CHALLENGE}/leaderboard?task=pose-tracking&split=test").json()["rows"]
    assert [(r["method_name"], r["team"], r["is_baseline"]) for r in rows] == [("argmax", "baselines", True)]
    assert rows[0]["metrics"]["mota"] is not None


@pytest.mark.parametrize("task,baseline,metric", [("body-3d", "lift3d", "mpjpe"), ("hand-3d", "hand25d", "epe3d_mean")])
def test_demo_3d_boards_list_their_baseline_with_the_evaluator_numbers(demo, task, baseline, metric):
    from evaluator.pose3d.evaluate import evaluate_body3d, evaluate_hand3d
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        body = client.get(f"/api/v1/challenges/{CHALLENGE}/leaderboard?task={task}&split=test").json()
        rows = body["rows"]
        assert [(r["method_name"], r["team"], r["is_baseline"]) for r in rows] == [(baseline, "baselines", True)]
        results = client.get(f"/api/v1/submissions/{rows[0]['submission_id']}").json()["results"]
        page = client.get(f"/challenges/{CHALLENGE}?task={task}&split=test")
    bench = settings.data_dir / "demo-benchmark"
    evaluate = evaluate_body3d if task == "body-3d" else evaluate_hand3d
    expected = evaluate(bench / "3d" / task / "test" / "gt", bench / "predictions" / baseline)
    assert results["num_sequences"] == expected["num_sequences"] > 0
    total = expected[metric]["total"] if task == "body-3d" else expected[metric]["root_relative"]["total"]
    assert rows[0]["metrics"][metric] == total
    assert body["sort"] == f"{metric}:asc"
    assert page.status_code == 200 and baseline in page.text


def test_demo_rerun_reuses_finished_submissions(demo):
    import baselines.runner

    settings, _ = demo
    patch = pytest.MonkeyPatch()
    patch.setattr(baselines.runner, "BASELINE_NAMES", ("argmax",))
    try:
        again = run_demo(settings, serve=False)
    finally:
        patch.undo()
    assert again["submissions"] == []
