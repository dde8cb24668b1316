"""Keypoint HOTA: hand-built cases, a slow direct reference (TrackEval's loops), properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from metric_builders import perfect_copy, pose, random_tracking_input, relabel, tracking_input
from scipy.optimize import linear_sum_assignment

from evaluator.joints import NUM_JOINTS
from evaluator.metrics.hota import ALPHAS, HotaStats, hota_result, hota_stats, merge_hota_stats
from evaluator.metrics.inputs import TrackingInput

EPS = np.finfo(float).eps


def reference_hota(inputs: list[TrackingInput]) -> dict[str, np.ndarray]:
    """TrackEval's HOTA written out with loops: per sequence, per joint, per frame dense matrices.

    Returns per-joint (15, 19) sums and the Total HOTA / DetA / AssA / LocA (fractions, mean over
    alphas) combined over sequences and joints by pooling counts with TP-weighted AssA and LocA.
    """
    tp = np.zeros((NUM_JOINTS, ALPHAS.size))
    fn, fp, assa_w, loca_w = (np.zeros_like(tp) for _ in range(4))
    for inp in inputs:
        for j in range(NUM_JOINTS):
            gt_ids = sorted(set(inp.gt_id[inp.gt_joint == j].tolist()))
            pr_ids = sorted(set(inp.pred_id[inp.pred_joint == j].tolist()))
            gi = {g: i for i, g in enumerate(gt_ids)}
            pi = {p: i for i, p in enumerate(pr_ids)}
            frames = []
            for f in range(inp.num_frames):
                g_entries = [e for e in range(inp.gt_joint.size) if inp.gt_joint[e] == j and inp.gt_frame[e] == f]
                p_entries = [e for e in range(inp.pred_joint.size) if inp.pred_joint[e] == j and inp.pred_frame[e] == f]
                sim = np.zeros((len(g_entries), len(p_entries)))
                for a, b, d in zip(inp.pair_gt, inp.pair_pred, inp.pair_dist):
                    if a in g_entries and b in p_entries:
                        sim[g_entries.index(a), p_entries.index(b)] = max(0.0, 1.0 - d / 0.5)
                frames.append(
                    (np.array([gi[inp.gt_id[e]] for e in g_entries], dtype=int),
                     np.array([pi[inp.pred_id[e]] for e in p_entries], dtype=int), sim)
                )
            potential = np.zeros((len(gt_ids), len(pr_ids)))
            gt_count = np.zeros((len(gt_ids), 1))
            pr_count = np.zeros((1, len(pr_ids)))
            for g_t, p_t, sim in frames:
                denom = sim.sum(0)[None, :] + sim.sum(1)[:, None] - sim
                sim_iou = np.zeros_like(sim)
                mask = denom > 0 + EPS
                sim_iou[mask] = sim[mask] / denom[mask]
                potential[g_t[:, None], p_t[None, :]] += sim_iou
                gt_count[g_t] += 1
                pr_count[0, p_t] += 1
            with np.errstate(invalid="ignore", divide="ignore"):
                alignment = potential / (gt_count + pr_count - potential)
            matches = [np.zeros_like(potential) for _ in ALPHAS]
            for g_t, p_t, sim in frames:
                if len(g_t) == 0:
                    fp[j] += len(p_t)
                    continue
                if len(p_t) == 0:
                    fn[j] += len(g_t)  # this frame's GT count (the fixed behaviour)
                    continue
                score = alignment[g_t[:, None], p_t[None, :]] * sim
                rows, cols = linear_sum_assignment(-score)
                for a, alpha in enumerate(ALPHAS):
                    ok = sim[rows, cols] >= alpha - EPS
                    n = int(ok.sum())
                    tp[j, a] += n
                    fn[j, a] += len(g_t) - n
                    fp[j, a] += len(p_t) - n
                    loca_w[j, a] += sim[rows[ok], cols[ok]].sum()
                    matches[a][g_t[rows[ok]], p_t[cols[ok]]] += 1
            for a in range(ALPHAS.size):
                mc = matches[a]
                ass = mc / np.maximum(1, gt_count + pr_count - mc)
                assa_w[j, a] += np.sum(mc * ass)
    t, n_fn, n_fp = tp.sum(0), fn.sum(0), fp.sum(0)
    det_a = t / np.maximum(1, t + n_fn + n_fp)
    ass_a = assa_w.sum(0) / np.maximum(1, t)
    loc_a = np.maximum(1e-10, loca_w.sum(0)) / np.maximum(1e-10, t)
    return {
        "tp": tp, "fn": fn, "fp": fp, "assa_sum": assa_w, "loca_sum": loca_w,
        "hota": np.sqrt(det_a * ass_a).mean(), "deta": det_a.mean(), "assa": ass_a.mean(), "loca": loc_a.mean(),
    }


def one_joint(frames, joint=0):
    """Frames given as (GT {id: x}, pred {id: x}) with one joint at (x, 0)."""
    return tracking_input(
        [({g: pose(x, joints=[joint]) for g, x in gts.items()}, {p: pose(x, joints=[joint]) for p, x in preds.items()})
         for gts, preds in frames]
    )


def test_perfect_predictions_score_100_everywhere():
    frames = [({1: pose(0.0), 2: pose(5.0)}, {7: pose(0.0), 8: pose(5.0)}) for _ in range(4)]
    result = hota_result(hota_stats(tracking_input(frames)))
    for name in ("hota", "deta", "assa", "loca"):
        assert result[name]["total"] == pytest.approx(100.0)
        assert result[name]["head_top"] == pytest.approx(100.0)


def test_frame_without_predictions_adds_only_its_own_gt_count_to_fn():
    # 3 frames with one GT joint each; predictions (perfect) only in frame 0.
    stats = hota_stats(one_joint([({1: 0.0}, {5: 0.0}), ({1: 0.0}, {}), ({1: 0.0}, {})]))
    assert stats.tp[0].tolist() == [1.0] * 19
    assert stats.fn[0].tolist() == [2.0] * 19  # the PoseTrack21 kit would count 3 + 3 = 6
    assert stats.fp[0].tolist() == [0.0] * 19


def test_frame_without_gt_adds_only_its_own_predictions_to_fp():
    stats = hota_stats(one_joint([({1: 0.0}, {5: 0.0}), ({}, {5: 0.0, 6: 3.0})]))
    assert stats.fp[0].tolist() == [2.0] * 19


def test_track_that_vanishes_and_returns_keeps_its_association():
    # GT id 1 in frames 0, 1, 3 (gone in frame 2); predicted id 9 follows it and returns too.
    frames = [({1: 0.0}, {9: 0.0}), ({1: 0.0}, {9: 0.0}), ({}, {}), ({1: 0.0}, {9: 0.0})]
    result = hota_result(hota_stats(one_joint(frames)))
    assert result["assa"]["right_ankle"] == pytest.approx(100.0)
    assert result["hota"]["right_ankle"] == pytest.approx(100.0)


def test_returning_track_under_a_new_id_halves_association():
    # GT id 1 over 4 frames; prediction id 9 for frames 0-1, id 10 for frames 2-3.
    frames = [({1: 0.0}, {9: 0.0}), ({1: 0.0}, {9: 0.0}), ({1: 0.0}, {10: 0.0}), ({1: 0.0}, {10: 0.0})]
    result = hota_result(hota_stats(one_joint(frames)))
    # Each TP's association: A = 2 / (4 + 2 - 2) = 0.5; DetA = 1, HOTA = sqrt(0.5).
    assert result["assa"]["right_ankle"] == pytest.approx(50.0)
    assert result["deta"]["right_ankle"] == pytest.approx(100.0)
    assert result["hota"]["right_ankle"] == pytest.approx(100.0 * math.sqrt(0.5))


def test_similarity_decides_which_alphas_count_a_match():
    # d = 0.25 gives S = 0.5: a TP for alphas 0.05 .. 0.50 (10 of them), a miss + FP above.
    stats = hota_stats(one_joint([({1: 0.0}, {5: 0.25})]))
    assert stats.tp[0].tolist() == [1.0] * 10 + [0.0] * 9
    result = hota_result(stats)
    assert result["deta"]["right_ankle"] == pytest.approx(100.0 * (10 + 9 * 0.0) / 19)
    assert result["loca"]["right_ankle"] == pytest.approx(100.0 * (10 * 0.5 + 9 * 1.0) / 19)


def test_all_predictions_far_away_give_zero():
    stats = hota_stats(one_joint([({1: 0.0, 2: 1.0}, {5: 10.0, 6: 20.0}) for _ in range(3)]))
    result = hota_result(stats)
    assert result["hota"]["total"] == 0.0
    assert stats.fn[0].tolist() == [6.0] * 19 and stats.fp[0].tolist() == [6.0] * 19


def test_joint_without_gt_and_predictions_is_nan_and_left_out_of_total():
    result = hota_result(hota_stats(one_joint([({1: 0.0}, {5: 0.0})], joint=3)))
    assert math.isnan(result["hota"]["right_ankle"])
    assert result["hota"]["left_hip"] == pytest.approx(100.0)
    assert result["hota"]["total"] == pytest.approx(100.0)


def test_conflicting_pairs_use_global_alignment():
    # Two GT ids close together, two predicted ids; in frame 2 both predictions sit between the
    # GTs. Alignment over frames 0-1 decides the assignment in frame 2, not the local similarity.
    frames = [
        ({1: 0.0, 2: 0.3}, {7: 0.0, 8: 0.3}),
        ({1: 0.0, 2: 0.3}, {7: 0.0, 8: 0.3}),
        ({1: 0.0, 2: 0.3}, {7: 0.16, 8: 0.14}),
    ]
    inp = one_joint(frames)
    result = hota_result(hota_stats(inp))
    ref = reference_hota([inp])
    assert result["hota"]["total"] == pytest.approx(100 * ref["hota"], abs=1e-9)
    # ids kept (7 -> 1, 8 -> 2), so at alpha 0.05 every TP has a perfect association; the local
    # similarity alone (S = 0.72 for 1-8 and 2-7 against 0.68) would have swapped them.
    assert result["per_alpha"]["assa"][0] == pytest.approx(100.0)


@pytest.mark.parametrize("seed", range(12))
def test_matches_slow_reference_on_random_sequences(seed):
    rng = np.random.default_rng(seed)
    inputs = [random_tracking_input(rng, num_frames=6, joints=3, spread=1.0) for _ in range(2)]
    stats = merge_hota_stats(hota_stats(inp) for inp in inputs)
    ref = reference_hota(inputs)
    for field in ("tp", "fn", "fp", "assa_sum", "loca_sum"):
        np.testing.assert_allclose(getattr(stats, field), ref[field], atol=1e-9)
    result = hota_result(stats)
    for name in ("hota", "deta", "assa", "loca"):
        assert result[name]["total"] == pytest.approx(100.0 * ref[name], abs=1e-9)


def test_stats_round_trip_through_arrays():
    stats = hota_stats(random_tracking_input(np.random.default_rng(3)))
    again = HotaStats.from_array(stats.to_array())
    np.testing.assert_array_equal(again.to_array(), stats.to_array())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_permuting_track_ids_changes_nothing(seed):
    rng = np.random.default_rng(seed)
    inp = random_tracking_input(rng, num_frames=5)
    gt_ids, pred_ids = np.unique(inp.gt_id), np.unique(inp.pred_id)
    gt_map = dict(zip(gt_ids.tolist(), rng.permutation(gt_ids + 5000).tolist()))
    pred_map = dict(zip(pred_ids.tolist(), rng.permutation(pred_ids).tolist()))
    a = hota_stats(inp).to_array()
    b = hota_stats(relabel(inp, gt_map, pred_map)).to_array()
    np.testing.assert_allclose(a, b, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), joint=st.integers(0, NUM_JOINTS - 1))
def test_far_away_false_positive_never_raises_hota(seed, joint):
    rng = np.random.default_rng(seed)
    inp = random_tracking_input(rng, num_frames=5)
    frame = int(rng.integers(0, inp.num_frames))
    extra = TrackingInput(
        num_frames=inp.num_frames,
        gt_joint=inp.gt_joint, gt_frame=inp.gt_frame, gt_id=inp.gt_id, gt_occluded=inp.gt_occluded,
        pred_joint=np.append(inp.pred_joint, joint),
        pred_frame=np.append(inp.pred_frame, frame),
        pred_id=np.append(inp.pred_id, 99999),
        pred_score=np.append(inp.pred_score, 1.0),
        pair_gt=inp.pair_gt, pair_pred=inp.pair_pred, pair_dist=inp.pair_dist,
    )
    before = hota_result(hota_stats(inp))
    after = hota_result(hota_stats(extra))
    for name in ("hota", "deta"):
        assert after[name]["total"] <= before[name]["total"] + 1e-12


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_perfect_predictions_of_random_scenes_score_100(seed):
    result = hota_result(hota_stats(perfect_copy(np.random.default_rng(seed))))
    for name in ("hota", "deta", "assa", "loca"):
        assert result[name]["total"] == pytest.approx(100.0)
