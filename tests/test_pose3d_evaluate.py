"""body-3d / hand-3d files -> metric dictionaries, and the pose3d / hand3d commands."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from evaluator.cli import cli
from evaluator.errors import InvalidInput
from evaluator.pose3d.evaluate import evaluate_body3d, evaluate_hand3d
from evaluator.pose3d.skeletons import H36M17_NAMES, HAND_KEYPOINT_NAMES

CAMERA = {"fx": 1000.0, "fy": 1000.0, "cx": 320.0, "cy": 240.0}


def _body_file(path, poses, skeleton="h36m17", frame_ids=None):
    frames = {}
    for i, pose in enumerate(poses):
        f = int(frame_ids[i]) if frame_ids is not None else i
        frames.setdefault(f, []).append({"track_id": 1, "joints_3d": np.asarray(pose).tolist()})
    doc = {"skeleton": skeleton, "camera": CAMERA, "frames": [{"frame_id": f, "people": p} for f, p in frames.items()]}
    path.write_text(json.dumps(doc))
    return path


def _gt_poses(n=4, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 17, 3)) * 200 + np.array([0, 0, 4000])


def test_translated_prediction_has_mpjpe_equal_to_the_offset_and_zero_aligned_errors(tmp_path):
    gt = _gt_poses()
    _body_file(tmp_path / "gt.json", gt)
    _body_file(tmp_path / "pred.json", gt + np.array([30.0, 40.0, 0.0]))
    result = evaluate_body3d(tmp_path / "gt.json", tmp_path / "pred.json")
    assert result["mpjpe"]["total"] == pytest.approx(50.0)
    assert result["mpjpe"]["left_wrist"] == pytest.approx(50.0)
    assert result["mpjpe_root_aligned"]["total"] == pytest.approx(0.0, abs=1e-9)
    assert result["pa_mpjpe"]["total"] == pytest.approx(0.0, abs=1e-9)
    assert result["pck3d_150"]["total"] == 100.0
    assert result["auc3d_0_150"]["total"] == pytest.approx(1.0)
    assert set(result["mpjpe"]) == {"total", *H36M17_NAMES}


def test_scaled_prediction_is_only_wrong_before_procrustes(tmp_path):
    gt = _gt_poses()
    pred = (gt - gt[:, :1]) * 2 + gt[:, :1]  # twice as large around the pelvis
    _body_file(tmp_path / "gt.json", gt)
    _body_file(tmp_path / "pred.json", pred)
    result = evaluate_body3d(tmp_path / "gt.json", tmp_path / "pred.json")
    expected = np.linalg.norm(gt - gt[:, :1], axis=-1).mean()
    assert result["mpjpe_root_aligned"]["total"] == pytest.approx(expected)
    assert result["mpjpe_root_aligned"]["pelvis"] == 0.0
    assert result["pa_mpjpe"]["total"] == pytest.approx(0.0, abs=1e-9)


def test_per_sequence_totals_and_folder_input(tmp_path):
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    gt = _gt_poses(2)
    _body_file(tmp_path / "gt" / "a.json", gt)
    _body_file(tmp_path / "gt" / "b.json", gt)
    _body_file(tmp_path / "pred" / "a.json", gt + np.array([0, 0, 10.0]))
    _body_file(tmp_path / "pred" / "b.json", gt + np.array([0, 0, 30.0]))
    result = evaluate_body3d(tmp_path / "gt", tmp_path / "pred")
    assert result["per_sequence"]["a"]["mpjpe"]["total"] == pytest.approx(10.0)
    assert result["per_sequence"]["b"]["mpjpe"]["total"] == pytest.approx(30.0)
    assert result["mpjpe"]["total"] == pytest.approx(20.0)
    assert result["num_poses"] == 4


def test_missing_predictions_and_skeleton_mismatch_are_all_reported(tmp_path):
    gt = _gt_poses(3)
    _body_file(tmp_path / "gt.json", gt)
    _body_file(tmp_path / "pred.json", gt[:1, :15], skeleton="posetrack15")
    with pytest.raises(InvalidInput) as info:
        evaluate_body3d(tmp_path / "gt.json", tmp_path / "pred.json")
    messages = [str(p) for p in info.value.report.errors]
    assert any("skeleton" in m and "'h36m17'" in m for m in messages)
    assert sum("no person for frame" in m for m in messages) == 2


def _hand_file(path, kp2d, kp3d, sides=("right",)):
    frames = [{"frame_id": i, "camera": CAMERA, "hands": [{"side": sides[i % len(sides)], "keypoints_2d": kp2d[i].tolist(),
                                                           "keypoints_3d": kp3d[i].tolist()}]}
              for i in range(len(kp2d))]
    path.write_text(json.dumps({"frames": frames}))


def test_hand_metrics_absolute_and_root_relative(tmp_path):
    rng = np.random.default_rng(3)
    kp2d = rng.uniform(0, 600, size=(3, 21, 2))
    kp3d = rng.normal(size=(3, 21, 3)) * 50 + np.array([0, 0, 500])
    _hand_file(tmp_path / "gt.json", kp2d, kp3d)
    # Whole-hand shift of 3/4 px and 30 mm: absolute errors 5 px / 30 mm, root-relative ones 0.
    _hand_file(tmp_path / "pred.json", kp2d + np.array([3.0, 4.0]), kp3d + np.array([0, 0, 30.0]))
    result = evaluate_hand3d(tmp_path / "gt.json", tmp_path / "pred.json")
    assert result["epe2d_mean"]["absolute"]["total"] == pytest.approx(5.0)
    assert result["epe2d_median"]["absolute"]["index_tip"] == pytest.approx(5.0)
    assert result["epe3d_mean"]["absolute"]["total"] == pytest.approx(30.0)
    assert result["epe3d_mean"]["root_relative"]["total"] == pytest.approx(0.0, abs=1e-9)
    assert result["auc2d_0_30"]["absolute"]["total"] == pytest.approx(25 / 30)
    assert result["auc3d_20_50"]["absolute"]["total"] == pytest.approx(20 / 30)
    assert result["auc3d_20_50"]["root_relative"]["total"] == pytest.approx(1.0)
    assert set(result["epe3d_mean"]["absolute"]) == {"total", *HAND_KEYPOINT_NAMES}


def test_hand_median_over_all_keypoints(tmp_path):
    kp2d = np.zeros((3, 21, 2))
    kp3d = np.ones((3, 21, 3)) * 100
    pred3d = kp3d.copy()
    pred3d[0, :, 0] += 10.0  # hand 0: 10 mm, hand 1: 20 mm, hand 2: 60 mm everywhere
    pred3d[1, :, 0] += 20.0
    pred3d[2, :, 0] += 60.0
    _hand_file(tmp_path / "gt.json", kp2d, kp3d)
    _hand_file(tmp_path / "pred.json", kp2d, pred3d)
    result = evaluate_hand3d(tmp_path / "gt.json", tmp_path / "pred.json")
    assert result["epe3d_median"]["absolute"]["total"] == pytest.approx(20.0)
    assert result["epe3d_mean"]["absolute"]["total"] == pytest.approx(30.0)


def test_pose3d_command_writes_json_and_exits_0(tmp_path):
    gt = _gt_poses()
    _body_file(tmp_path / "gt.json", gt)
    _body_file(tmp_path / "pred.json", gt + np.array([0, 0, 10.0]))
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["pose3d", str(tmp_path / "gt.json"), str(tmp_path / "pred.json"), "--output-json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert {"mpjpe", "mpjpe_root_aligned", "pa_mpjpe", "pck3d_150", "auc3d_0_150"} <= set(data)
    assert data["mpjpe"]["total"] == pytest.approx(10.0)


def test_pose3d_command_exits_2_and_prints_every_problem(tmp_path):
    (tmp_path / "gt.json").write_text(json.dumps({"skeleton": "h36m17", "camera": CAMERA, "frames": [
        {"frame_id": 0, "people": [{"track_id": 1, "joints_3d": [[0, 0]] * 17}]},
        {"frame_id": "one", "people": []}]}))
    _body_file(tmp_path / "pred.json", _gt_poses(1))
    res = CliRunner().invoke(cli, ["pose3d", str(tmp_path / "gt.json"), str(tmp_path / "pred.json")])
    assert res.exit_code == 2
    assert "frames[0].people[0].joints_3d" in res.stderr
    assert "frames[1].frame_id" in res.stderr


def test_hand3d_command_exits_2_on_missing_field(tmp_path):
    kp = np.zeros((1, 21, 2))
    _hand_file(tmp_path / "gt.json", kp, np.ones((1, 21, 3)))
    doc = json.loads((tmp_path / "gt.json").read_text())
    del doc["frames"][0]["hands"][0]["keypoints_3d"]
    (tmp_path / "pred.json").write_text(json.dumps(doc))
    res = CliRunner().invoke(cli, ["hand3d", str(tmp_path / "gt.json"), str(tmp_path / "pred.json")])
    assert res.exit_code == 2
    assert "frames[0].hands[0].keypoints_3d" in res.stderr


def test_error_arrays_survive_serialisation_and_merge_to_the_same_summary():
    from evaluator.pose3d.evaluate import BodyErrors, body_errors, merge_body_errors, summarize_body
    from evaluator.pose3d.skeletons import SKELETONS

    gt = _gt_poses(6)
    pred = gt + np.random.default_rng(1).normal(size=gt.shape) * 20
    w = SKELETONS["h36m17"].root_weights
    parts = [body_errors(gt[:2], pred[:2], w), body_errors(gt[2:], pred[2:], w)]
    restored = [BodyErrors.from_bytes(p.to_bytes()) for p in parts]
    whole = summarize_body(body_errors(gt, pred, w), H36M17_NAMES)
    assert summarize_body(merge_body_errors(restored), H36M17_NAMES) == whole


def test_validation_reports_unreadable_files_and_missing_sequences_together_without_metrics(tmp_path):
    from evaluator.pose3d.evaluate import validate_body3d, validate_hand3d

    gt, pred = tmp_path / "gt", tmp_path / "pred"
    gt.mkdir()
    pred.mkdir()
    for name in ("a", "b", "c"):
        _body_file(gt / f"{name}.json", _gt_poses(seed=ord(name)))
    _body_file(pred / "a.json", _gt_poses(seed=ord("a")))
    (pred / "b.json").write_text("{not json")  # unreadable; c.json is missing altogether
    report, evaluated = validate_body3d(gt, pred)
    messages = [str(p) for p in report.errors]
    assert any("b.json" in m for m in messages), messages
    assert any("c.json" in m and "no prediction file" in m for m in messages), messages
    assert not any("b.json" in m and "no prediction file" in m for m in messages), messages  # said once
    assert evaluated == 1
    with pytest.raises(InvalidInput) as caught:  # evaluation refuses with the same problems
        evaluate_body3d(gt, pred)
    assert [str(p) for p in caught.value.report.errors] == messages

    _body_file(pred / "b.json", _gt_poses(seed=ord("b")))
    _body_file(pred / "c.json", _gt_poses(seed=ord("c")))
    report, evaluated = validate_body3d(gt, pred)
    assert report.ok and evaluated == 3

    kp2d = np.random.default_rng(0).uniform(0, 300, (2, 21, 2))
    kp3d = np.random.default_rng(1).normal(size=(2, 21, 3)) * 30 + np.array([0, 0, 500])
    _hand_file(tmp_path / "hand_gt.json", kp2d, kp3d)
    (tmp_path / "hand_pred.json").write_text(json.dumps({"frames": []}))
    report, evaluated = validate_hand3d(tmp_path / "hand_gt.json", tmp_path / "hand_pred.json")
    assert not report.ok and evaluated == 1  # one sequence paired, its hands missing
