"""The posetrack protocol on hand-built cases whose numbers follow from the definitions.

Head size 30 px (threshold 15 px); every person has all 15 joints unless stated.
"""

from __future__ import annotations

import pytest
from posetrack_builders import person, sequence, write

from evaluator.evaluate import evaluate
from evaluator.formats import load_collection


def run(tmp_path, gt_frames, pred_frames, protocol="posetrack", gt_kwargs=None, **kwargs):
    write(tmp_path / "gt", {"000001_mpii_test": sequence(gt_frames, **(gt_kwargs or {}))})
    write(tmp_path / "pred", {"000001_mpii_test": sequence(pred_frames, **kwargs)})
    gt, r1 = load_collection(tmp_path / "gt", "gt")
    pred, r2 = load_collection(tmp_path / "pred", "pred")
    assert r1.ok and r2.ok, r1.problems + r2.problems
    return evaluate(gt, pred, protocol=protocol)


def test_perfect_predictions_score_100_and_count_every_frame(tmp_path):
    gt = [[person(1, 100, 100)] for _ in range(3)]
    pred = [[person(7, 100, 100)] for _ in range(3)]
    result = run(tmp_path, gt, pred)
    assert result["pose_estimation"]["ap"]["total"] == 100.0
    assert result["pose_tracking"]["mota"]["total"] == 100.0
    assert result["pose_tracking"]["motp"]["total"] == 100.0
    # The last frame counts: 3 objects per joint (poseval skips it and counts 2).
    assert result["pose_tracking"]["counts"]["nose"]["objects"] == 3
    poseval = run(tmp_path, gt, pred, protocol="poseval")
    assert poseval["pose_tracking"]["counts"]["nose"]["objects"] == 2


def test_frame_without_gt_makes_its_predictions_false_positives(tmp_path):
    gt = [[person(1, 100, 100)], []]
    pred = [[person(1, 100, 100, joint_score=0.9)], [person(2, 300, 100, joint_score=0.8)]]
    result = run(tmp_path, gt, pred)
    pe, pt = result["pose_estimation"], result["pose_tracking"]
    # Per joint: detections (0.9, TP), (0.8, FP); 1 GT -> AP 100, precision 50, recall 100.
    assert pe["ap"]["nose"] == 100.0
    assert pe["precision"]["nose"] == 50.0
    assert pe["recall"]["nose"] == 100.0
    # MOTA = 1 - (0 misses + 1 FP + 0 switches) / 1 object = 0.
    assert pt["counts"]["nose"] == {"objects": 1, "matches": 1, "misses": 0, "false_positives": 1, "switches": 0}
    assert pt["mota"]["nose"] == 0.0


def test_empty_prediction_frame_counts_its_real_misses(tmp_path):
    gt = [[person(1, 100, 100), person(2, 400, 100)] for _ in range(3)]
    pred = [[person(1, 100, 100), person(2, 400, 100)], [], [person(1, 100, 100), person(2, 400, 100)]]
    result = run(tmp_path, gt, pred)
    counts = result["pose_tracking"]["counts"]["head_top"]
    # 6 objects, the 2 of the empty frame missed: MOTA = 1 - 2/6.
    assert counts == {"objects": 6, "matches": 4, "misses": 2, "false_positives": 0, "switches": 0}
    assert result["pose_tracking"]["mota"]["head_top"] == pytest.approx(100 * (1 - 2 / 6))
    # poseval replaces the empty frame by 1 dummy miss + 1 dummy FP and skips the last frame.
    poseval = run(tmp_path, gt, pred, protocol="poseval")
    assert poseval["pose_tracking"]["counts"]["head_top"] == {
        "objects": 3, "matches": 2, "misses": 1, "false_positives": 1, "switches": 0,
    }


def test_identity_switch_is_counted_once(tmp_path):
    gt = [[person(1, 100, 100)] for _ in range(3)]
    pred = [[person(5, 100, 100)], [person(5, 100, 100)], [person(6, 100, 100)]]
    result = run(tmp_path, gt, pred)
    counts = result["pose_tracking"]["counts"]["nose"]
    assert counts["switches"] == 1 and counts["matches"] == 3
    assert result["pose_tracking"]["mota"]["nose"] == pytest.approx(100 * (1 - 1 / 3))


def test_joint_outside_threshold_is_a_miss_and_a_false_positive(tmp_path):
    gt = [[person(1, 100, 100)]]
    # 16 px right: beyond 15 px for every joint, yet the person has pck 0 -> unmatched.
    pred = [[person(1, 100, 100, shift=(16.0, 0.0))]]
    result = run(tmp_path, gt, pred)
    assert result["pose_estimation"]["ap"]["total"] == 0.0
    assert result["pose_tracking"]["counts"]["nose"] == {
        "objects": 1, "matches": 0, "misses": 1, "false_positives": 1, "switches": 0,
    }
    # 15 px is within the threshold (d = 0.5 exactly).
    result = run(tmp_path, gt, [[person(1, 100, 100, shift=(15.0, 0.0))]])
    assert result["pose_estimation"]["ap"]["total"] == 100.0
    assert result["pose_tracking"]["motp"]["nose"] == pytest.approx(50.0)


def test_ignore_region_removes_gt_and_predicted_joints_inside(tmp_path):
    # Person 2 at x=400 lies inside the polygon; it is neither a miss (GT) nor an FP (pred).
    polygon = [(300, 0), (500, 0), (500, 400), (300, 400)]
    gt = [[person(1, 100, 100), person(2, 400, 100)]]
    pred = [[person(1, 100, 100), person(9, 420, 100)]]
    result = run(tmp_path, gt, pred, gt_kwargs={"ignore": {0: [polygon]}})
    assert result["pose_estimation"]["ap"]["total"] == 100.0
    assert result["pose_estimation"]["precision"]["total"] == 100.0
    assert result["pose_tracking"]["counts"]["nose"] == {
        "objects": 1, "matches": 1, "misses": 0, "false_positives": 0, "switches": 0,
    }


def test_equal_scores_form_one_threshold_step_whatever_the_order(tmp_path):
    gt = [[person(1, 100, 100), person(2, 400, 100)]]
    hit = person(1, 100, 100, joint_score=0.5)
    far = person(2, 800, 400, joint_score=0.5)
    # Per joint: (0.5, TP), (0.5, FP), 2 GT -> one PR point (precision 0.5, recall 0.5): AP 25.
    for pred in ([[hit, far]], [[far, hit]]):
        result = run(tmp_path, gt, pred)
        assert result["pose_estimation"]["ap"]["nose"] == pytest.approx(25.0)


def test_unlabeled_frames_are_not_evaluated(tmp_path):
    gt = [[person(1, 100, 100)], [], [person(1, 100, 100)]]
    pred = [[person(1, 100, 100)], [person(4, 500, 100)], [person(1, 100, 100)]]
    result = run(tmp_path, gt, pred, gt_kwargs={"labeled": [True, False, True]})
    assert result["pose_tracking"]["mota"]["total"] == 100.0
    assert result["pose_estimation"]["precision"]["total"] == 100.0


def test_frames_align_by_image_id_not_by_position(tmp_path):
    gt = [[person(1, 100, 100)], [person(1, 200, 100)]]
    write(tmp_path / "gt", {"000001_mpii_test": sequence(gt)})
    doc = sequence([[person(1, 100, 100)], [person(1, 200, 100)]])
    doc["images"].reverse()  # same ids, other order
    write(tmp_path / "pred", {"000001_mpii_test": doc})
    gt_c, _ = load_collection(tmp_path / "gt", "gt")
    pred_c, _ = load_collection(tmp_path / "pred", "pred")
    result = evaluate(gt_c, pred_c)
    assert result["pose_tracking"]["mota"]["total"] == 100.0


def test_occlusion_aware_scoring_forgives_unpredicted_occluded_joints(tmp_path):
    # GT with flags: 2 = visible, 1 = occluded (nose and head_top occluded).
    gt = [[person(1, 100, 100, visibility=2, occluded=("nose", "head_top"))]]
    pred = [[person(1, 100, 100, drop=("nose", "head_top"))]]
    result = run(tmp_path, gt, pred)
    assert result["pose_estimation"]["recall"]["nose"] == 0.0  # plain: a miss
    occ = result["pose_estimation_occlusion"]
    assert occ["ap"]["nose"] is None  # no GT left for that joint: undefined
    assert occ["ap"]["total"] == 100.0
    assert result["pose_tracking_occlusion"]["mota"]["total"] == 100.0
    assert result["pose_tracking"]["mota"]["nose"] == 0.0
