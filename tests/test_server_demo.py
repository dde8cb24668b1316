"""The demo: synthetic benchmark loaded as ``posetrack-synth``, baselines submitted through the
queue as reference submissions of team ``baselines`` (here only the fast ``argmax`` baseline)."""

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
    assert len(outcome["statuses"]) == 2  # argmax on the pose-estimation and pose-tracking test splits
    assert set(outcome["statuses"].values()) == {"finished"}


def test_demo_challenge_has_val_and_test_for_both_tasks(demo):
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        challenges = {c["slug"]: c for c in client.get("/api/v1/challenges").json()}
    assert challenges[CHALLENGE]["tasks"] == [{"task": "pose-estimation", "splits": ["test", "val"]},
                                               {"task": "pose-tracking", "splits": ["test", "val"]}]


def test_demo_leaderboard_lists_the_baseline_with_its_badge(demo):
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        rows = client.get(f"/api/v1/challenges/{CHALLENGE}/leaderboard?task=pose-tracking&split=test").json()["rows"]
    assert [(r["method_name"], r["team"], r["is_baseline"]) for r in rows] == [("argmax", "baselines", True)]
    assert rows[0]["metrics"]["mota"] is not None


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
