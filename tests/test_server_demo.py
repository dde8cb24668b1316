"""The demo: synthetic benchmark loaded as ``posetrack-synth``, baselines submitted through the
queue as reference submissions of team ``baselines`` (here only the fast ``argmax`` 2D baseline,
plus the 3D tasks' ``lift3d`` and ``hand25d``)."""

from __future__ import annotations

import contextlib
import csv
import io
import re
from urllib.parse import urlsplit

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
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):
            outcome = run_demo(settings, serve=False)
    finally:
        patch.undo()
    return settings, {**outcome, "printed": printed.getvalue()}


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


def test_demo_leaderboard_link_opens_the_pose_tracking_test_board(demo):
    from server.api.app import create_app

    settings, outcome = demo
    url = re.search(r"leaderboard page: (\S+)", outcome["printed"]).group(1)
    parts = urlsplit(url)
    with TestClient(create_app(settings, start_worker=False)) as client:
        page = client.get(f"{parts.path}?{parts.query}")
    assert page.status_code == 200
    assert "Pose tracking leaderboard, test split" in page.text


def _page_columns(html: str) -> list[str]:
    return re.findall(r'<th scope="col"[^>]* data-key="([^"]+)"', html)


@pytest.mark.parametrize("task", ["pose-estimation", "pose-tracking", "body-3d", "hand-3d"])
def test_exports_carry_every_column_the_page_shows(demo, task):
    """The board page's columns are the JSON export's row keys and the CSV's columns; every
    interval the page shows is in both exports; ``sort=`` takes every numeric column."""
    from server.api.app import create_app
    from server.tasks import TASKS

    settings, _ = demo
    api = f"/api/v1/challenges/{CHALLENGE}/leaderboard?task={task}&split=test"
    with TestClient(create_app(settings, start_worker=False)) as client:
        html = client.get(f"/challenges/{CHALLENGE}?task={task}&split=test").text
        body = client.get(api).json()
        table = list(csv.DictReader(io.StringIO(client.get(api + "&format=csv").text)))
        numeric = [k for k in _page_columns(html) if k not in ("rank", "method_name", "team", "submitted_at")]
        sorted_ok = {key: client.get(api + f"&sort={key}").status_code for key in numeric}
    columns = _page_columns(html)
    assert columns[:3] == ["rank", "method_name", "team"] and columns[-1] == "submitted_at"
    row = body["rows"][0]
    export_keys = [k for k in row if not isinstance(row[k], dict)] + list(row["metrics"])
    assert set(columns) <= set(export_keys)
    assert list(row["metrics"]) == numeric == [m.key for m in TASKS[task].metrics]
    assert set(columns) <= set(table[0])
    assert all(table[0][key] != "" for key in numeric if row["metrics"][key] is not None)
    for key in numeric:
        if row["metrics"][key] is not None:
            assert float(table[0][key]) == row["metrics"][key]
    shown = re.findall(r'<td data-value="[^"]*">[^<]*<span class="ci"> \[([^,]+), ([^\]]+)\]', html)
    intervals = {k: v for k, v in row["ci95"].items() if v is not None}
    assert len(shown) == len(intervals)
    for key, (low, high) in intervals.items():
        assert (float(table[0][f"{key}.ci95_low"]), float(table[0][f"{key}.ci95_high"])) == (low, high)
    if task == "pose-tracking":  # the demo evaluates with the bootstrap: the tracking board shows intervals
        assert {"mota", "hota", "idf1"} <= set(intervals) and row["metrics"]["hota"] is not None
    joint_columns = [k for k in table[0] if k.startswith(TASKS[task].per_joint + ".") and k not in numeric
                     and not k.endswith(("ci95_low", "ci95_high"))]
    assert joint_columns == [f"{TASKS[task].per_joint}.{j}" for j in row["per_joint"][TASKS[task].per_joint]]
    assert set(sorted_ok.values()) == {200}
    # what produced the numbers: the page's "Scored by" tooltip, in both exports
    scored = re.findall(r'title="Scored by evaluator ([^,"]+), GT ([0-9a-f]+)"', html)
    assert scored[0] == (row["evaluator_version"], row["gt_version"]) == \
        (table[0]["evaluator_version"], table[0]["gt_version"])
    assert len(scored) == len(body["rows"])


@pytest.mark.parametrize("task,present,absent", [
    ("pose-tracking", ["PCKh@0.5", "15 PoseTrack joints"], ["MPJPE", "EPE3D"]),
    ("body-3d", ["MPJPE", "skeleton"], ["PCKh", "15 "]),
    ("hand-3d", ["EPE3D", "21 hand keypoints"], ["PCKh", "15 "]),
])
def test_footer_describes_the_board_it_is_on(demo, task, present, absent):
    from server.api.app import create_app

    settings, _ = demo
    with TestClient(create_app(settings, start_worker=False)) as client:
        page = client.get(f"/challenges/{CHALLENGE}?task={task}&split=test").text
        index = client.get("/").text
    footer = re.search(r"<footer>(.*?)</footer>", page, re.S).group(1)
    assert all(p in footer for p in present) and not any(a in footer for a in absent)
    index_footer = re.search(r"<footer>(.*?)</footer>", index, re.S).group(1)
    assert not any(word in index_footer for word in ("PCKh", "MPJPE", "EPE", "joints"))
