"""Every poseval conformance case, loaded with ``--protocol poseval`` and submitted through the
API (embedded mode), returns exactly its ``expected.json`` totals (1e-6 absolute, percent)."""

from __future__ import annotations

import json

import pytest
from conftest import data_path
from server_helpers import embedded_env, submit, wait_status, zip_folder

CASES = ["all_pred_empty", "basic", "basic_pt17", "duplicates", "empty_pred_seq", "handcrafted_tiny", "id_switches",
         "ignore_regions", "missing_scores", "perfect", "perfect_one_switch", "sparse_labels"]
METRICS = {"pose-estimation": ("pose_estimation", {"ap": "ap", "precision": "ap_precision", "recall": "ap_recall"}),
           "pose-tracking": ("pose_tracking", {"mota": "mota", "motp": "motp_2017", "precision": "mot_precision",
                                               "recall": "mot_recall"})}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = data_path("poseval")
    gts = [(case.replace("_", "-"), task, "test", root / case / "gt", "poseval") for case in CASES for task in METRICS]
    with embedded_env(tmp_path_factory.mktemp("conformance"), gts, daily_quota=1000, total_quota=1000) as environment:
        yield environment


@pytest.mark.parametrize("task", list(METRICS))
@pytest.mark.parametrize("case", CASES)
def test_conformance_case_through_the_api(env, case, task):
    folder = data_path("poseval", case)
    expected = json.loads((folder / "expected.json").read_text())
    response = submit(env.client, "", env.user_token, case.replace("_", "-"), task, "test", zip_folder(folder / "pred"))
    assert response.status_code == 202, response.text
    body = wait_status(env.client, "", response.json()["id"], token=env.user_token)
    assert (body["status"], body["error"]) == ("finished", None)
    section, names = METRICS[task]
    for metric, key in names.items():
        got = [body["results"][section][metric][joint] for joint in expected["index_order"]]
        want = expected["total"][key]
        assert [g is None for g in got] == [w is None for w in want], metric
        assert [g for g in got if g is not None] == pytest.approx([w for w in want if w is not None], abs=1e-6), metric
