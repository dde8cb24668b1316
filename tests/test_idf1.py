"""Keypoint IDF1: hand-built cases, agreement with motmetrics, properties."""

from __future__ import annotations

import math

import motmetrics as mm
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from metric_builders import perfect_copy, pose, random_tracking_input, relabel, tracking_input

from evaluator.joints import NUM_JOINTS
from evaluator.metrics.idf1 import IdStats, idf1_result, idf1_stats, merge_id_stats
from evaluator.metrics.inputs import TrackingInput


def one_joint(frames, joint=0):
    return tracking_input(
        [({g: pose(x, joints=[joint]) for g, x in gts.items()}, {p: pose(x, joints=[joint]) for p, x in preds.items()})
         for gts, preds in frames]
    )


def motmetrics_counts(inp: TrackingInput, joint: int) -> tuple[int, int, int]:
    """IDTP, IDFP, IDFN of one joint from a motmetrics accumulator fed the gated distances."""
    acc = mm.MOTAccumulator(auto_id=True)
    for f in range(inp.num_frames):
        g = np.flatnonzero((inp.gt_joint == joint) & (inp.gt_frame == f))
        p = np.flatnonzero((inp.pred_joint == joint) & (inp.pred_frame == f))
        dist = np.full((g.size, p.size), np.nan)
        for a, b, d in zip(inp.pair_gt, inp.pair_pred, inp.pair_dist):
            if a in g and b in p:
                dist[np.flatnonzero(g == a)[0], np.flatnonzero(p == b)[0]] = d
        acc.update(inp.gt_id[g].tolist(), inp.pred_id[p].tolist(), dist)
    summary = mm.metrics.create().compute(acc, metrics=["idtp", "idfp", "idfn"], name="x")
    return int(summary["idtp"].iloc[0]), int(summary["idfp"].iloc[0]), int(summary["idfn"].iloc[0])


def test_perfect_predictions_score_100():
    frames = [({1: pose(0.0), 2: pose(5.0)}, {7: pose(0.0), 8: pose(5.0)}) for _ in range(3)]
    result = idf1_result(idf1_stats(tracking_input(frames)))
    assert result["idf1"]["total"] == 100.0
    assert result["idp"]["nose"] == 100.0 and result["idr"]["nose"] == 100.0


def test_identity_switch_halfway_gives_idf1_one_half():
    # GT id 1 over 4 frames, predicted id 9 then id 10: the best global match keeps 2 frames.
    stats = idf1_stats(one_joint([({1: 0.0}, {9: 0.0})] * 2 + [({1: 0.0}, {10: 0.0})] * 2))
    assert (stats.idtp[0], stats.idfp[0], stats.idfn[0]) == (2, 2, 2)
    assert idf1_result(stats)["idf1"]["right_ankle"] == 50.0


def test_track_that_vanishes_and_returns_under_its_id_counts_fully():
    frames = [({1: 0.0}, {9: 0.0}), ({}, {}), ({1: 0.0}, {9: 0.0})]
    assert idf1_result(idf1_stats(one_joint(frames)))["idf1"]["right_ankle"] == 100.0


def test_empty_frames_and_missing_predictions_are_false_negatives():
    stats = idf1_stats(one_joint([({1: 0.0}, {9: 0.0}), ({}, {}), ({1: 0.0}, {})]))
    assert (stats.idtp[0], stats.idfp[0], stats.idfn[0]) == (1, 0, 1)
    assert idf1_result(stats)["idf1"]["right_ankle"] == pytest.approx(100 * 2 / 3)


def test_all_predictions_far_away_give_zero():
    stats = idf1_stats(one_joint([({1: 0.0, 2: 1.0}, {5: 10.0, 6: 20.0})] * 3))
    assert idf1_result(stats)["idf1"]["total"] == 0.0
    assert (stats.idfp[0], stats.idfn[0]) == (6, 6)


def test_joint_without_gt_and_predictions_is_nan():
    result = idf1_result(idf1_stats(one_joint([({1: 0.0}, {5: 0.0})], joint=4)))
    assert math.isnan(result["idf1"]["right_ankle"])
    assert result["idf1"]["left_knee"] == 100.0 and result["idf1"]["total"] == 100.0


def test_total_pools_counts_over_joints():
    # Joint 0: IDTP 1 of 1; joint 1: 0 of 3 GT with 3 far predictions -> 2*1 / (2*1 + 3 + 3).
    frames = [({1: pose(0.0, joints=[0, 1])}, {5: pose(0.0, joints=[0])})]
    frames += [({1: pose(0.0, joints=[1])}, {5: pose(9.0, joints=[1])})] * 2
    frames[0][1][6] = pose(9.0, joints=[1])
    result = idf1_result(idf1_stats(tracking_input(frames)))
    assert result["idf1"]["total"] == pytest.approx(100 * 2 / 8)
    assert result["counts"]["idtp"]["total"] == 1


def test_sequences_merge_by_adding_counts():
    a = idf1_stats(one_joint([({1: 0.0}, {9: 0.0})]))
    b = idf1_stats(one_joint([({1: 0.0}, {})]))
    merged = merge_id_stats([a, b])
    assert (merged.idtp[0], merged.idfn[0]) == (1, 1)
    np.testing.assert_array_equal(IdStats.from_array(merged.to_array()).to_array(), merged.to_array())


@pytest.mark.parametrize("seed", range(10))
def test_agrees_with_motmetrics_on_random_sequences(seed):
    rng = np.random.default_rng(seed)
    inp = random_tracking_input(rng, num_frames=7, num_gt_tracks=4, num_pred_tracks=5, joints=3, spread=1.2)
    stats = idf1_stats(inp)
    for j in range(3):
        assert (int(stats.idtp[j]), int(stats.idfp[j]), int(stats.idfn[j])) == motmetrics_counts(inp, j)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_permuting_track_ids_changes_nothing(seed):
    rng = np.random.default_rng(seed)
    inp = random_tracking_input(rng, num_frames=5)
    gt_ids, pred_ids = np.unique(inp.gt_id), np.unique(inp.pred_id)
    gt_map = dict(zip(gt_ids.tolist(), rng.permutation(gt_ids).tolist()))
    pred_map = dict(zip(pred_ids.tolist(), rng.permutation(pred_ids + 3).tolist()))
    a = idf1_stats(inp).to_array()
    b = idf1_stats(relabel(inp, gt_map, pred_map)).to_array()
    np.testing.assert_array_equal(a, b)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), joint=st.integers(0, NUM_JOINTS - 1))
def test_far_away_false_positive_never_raises_idf1(seed, joint):
    rng = np.random.default_rng(seed)
    inp = random_tracking_input(rng, num_frames=5)
    extra = TrackingInput(
        num_frames=inp.num_frames,
        gt_joint=inp.gt_joint, gt_frame=inp.gt_frame, gt_id=inp.gt_id, gt_occluded=inp.gt_occluded,
        pred_joint=np.append(inp.pred_joint, joint),
        pred_frame=np.append(inp.pred_frame, int(rng.integers(0, inp.num_frames))),
        pred_id=np.append(inp.pred_id, 99999),
        pred_score=np.append(inp.pred_score, 1.0),
        pair_gt=inp.pair_gt, pair_pred=inp.pair_pred, pair_dist=inp.pair_dist,
    )
    before = idf1_result(idf1_stats(inp))["idf1"]["total"]
    after = idf1_result(idf1_stats(extra))["idf1"]["total"]
    assert after <= before


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_perfect_predictions_of_random_scenes_score_100(seed):
    result = idf1_result(idf1_stats(perfect_copy(np.random.default_rng(seed))))
    assert result["idf1"]["total"] == 100.0
    assert result["idp"]["total"] == 100.0 and result["idr"]["total"] == 100.0
