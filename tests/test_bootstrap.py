"""Bootstrap intervals: resampling, each headline statistic against explicit resampled evaluations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from metric_builders import detection_input, pose, random_tracking_input, tracking_input

from evaluator.joints import NUM_JOINTS
from evaluator.metrics.average_precision import average_precision, merge_detections, nanmean_total
from evaluator.metrics.bootstrap import (
    bootstrap_ci,
    headline_cis,
    hota_ci,
    idf1_ci,
    map_ci,
    mota_ci,
    percentile_interval,
    resample_weights,
    weighted_total_map,
)
from evaluator.metrics.hota import hota_result, hota_stats, merge_hota_stats
from evaluator.metrics.idf1 import idf1_result, idf1_stats, merge_id_stats


def picks(num_sequences: int, n: int, seed: int) -> np.ndarray:
    """The resampled sequence indices behind ``resample_weights`` (same generator, same draws)."""
    return np.random.default_rng(seed).integers(0, num_sequences, size=(n, num_sequences))


def random_detections(rng: np.random.Generator, size: int, ties: bool = False):
    joint = rng.integers(0, NUM_JOINTS, size)
    score = rng.random(size)
    if ties:
        score = np.round(score, 1)
    is_tp = rng.random(size) < score
    num_gt = np.bincount(joint[is_tp], minlength=NUM_JOINTS) + rng.integers(0, 3, NUM_JOINTS)
    return detection_input(joint, score, is_tp, num_gt)


def test_resample_weights_are_seeded_counts_summing_to_the_sequence_count():
    a = resample_weights(7, n=50, seed=3)
    assert a.shape == (50, 7)
    np.testing.assert_array_equal(a.sum(axis=1), np.full(50, 7.0))
    np.testing.assert_array_equal(a, resample_weights(7, n=50, seed=3))
    assert not np.array_equal(a, resample_weights(7, n=50, seed=4))
    expected = np.stack([np.bincount(row, minlength=7) for row in picks(7, 50, 3)])
    np.testing.assert_array_equal(a, expected)


def test_percentile_interval_uses_linear_quantiles_and_skips_nan():
    values = np.append(np.arange(101, dtype=float), np.nan)
    assert percentile_interval(values) == pytest.approx((2.5, 97.5), abs=1e-12)
    assert all(math.isnan(v) for v in percentile_interval(np.array([np.nan])))


def test_single_sequence_gives_a_degenerate_interval():
    stats = np.array([[3.0, 4.0]])
    assert bootstrap_ci(stats, lambda s: s[:, 0] / s[:, 1], n=20) == (0.75, 0.75)


def test_mota_interval_matches_explicit_resampling():
    rng = np.random.default_rng(0)
    s = 9
    objects = rng.integers(5, 50, size=(s, NUM_JOINTS)).astype(float)
    objects[:, 3] = 0  # a joint without GT anywhere is left out of Total
    misses = np.floor(objects * rng.random((s, NUM_JOINTS)) * 0.5)
    fps = rng.integers(0, 20, size=(s, NUM_JOINTS)).astype(float)
    switches = rng.integers(0, 3, size=(s, NUM_JOINTS)).astype(float)
    values = []
    for idx in picks(s, 200, 5):
        o, m, f, w = (a[idx].sum(axis=0) for a in (objects, misses, fps, switches))
        per_joint = [100 * (1 - (m[j] + f[j] + w[j]) / o[j]) for j in range(NUM_JOINTS) if o[j] > 0]
        values.append(np.mean(per_joint))
    expected = np.quantile(values, [0.025, 0.975])
    assert mota_ci(objects, misses, fps, switches, n=200, seed=5) == pytest.approx(tuple(expected), abs=1e-9)


def test_idf1_and_hota_intervals_match_explicit_resampling():
    rng = np.random.default_rng(1)
    inputs = [random_tracking_input(rng, num_frames=4, joints=4) for _ in range(6)]
    id_stats = [idf1_stats(inp) for inp in inputs]
    h_stats = [hota_stats(inp) for inp in inputs]
    idf1_values, hota_values = [], []
    for idx in picks(len(inputs), 100, 2):
        idf1_values.append(idf1_result(merge_id_stats(id_stats[i] for i in idx))["idf1"]["total"])
        hota_values.append(hota_result(merge_hota_stats(h_stats[i] for i in idx))["hota"]["total"])
    assert idf1_ci(id_stats, n=100, seed=2) == pytest.approx(tuple(np.quantile(idf1_values, [0.025, 0.975])), abs=1e-9)
    assert hota_ci(h_stats, n=100, seed=2) == pytest.approx(tuple(np.quantile(hota_values, [0.025, 0.975])), abs=1e-9)


@pytest.mark.parametrize("ties", [False, True])
def test_weighted_map_equals_average_precision_of_the_resampled_concatenation(ties):
    rng = np.random.default_rng(7)
    dets = [random_detections(rng, int(rng.integers(0, 80)), ties) for _ in range(6)]
    weights = resample_weights(6, n=12, seed=1)
    values = weighted_total_map(dets, weights)
    for b in range(12):
        repeated = [d for s, d in enumerate(dets) for _ in range(int(weights[b, s]))]
        expected = nanmean_total(average_precision(merge_detections(repeated), ties="grouped").ap)
        assert values[b] == pytest.approx(expected, abs=1e-9)


def test_exact_map_interval_matches_explicit_resampling():
    rng = np.random.default_rng(11)
    dets = [random_detections(rng, int(rng.integers(10, 60))) for _ in range(8)]
    values = []
    for idx in picks(8, 60, 9):
        merged = merge_detections([dets[i] for i in idx])
        values.append(nanmean_total(average_precision(merged, ties="grouped").ap))
    expected = tuple(np.quantile(values, [0.025, 0.975]))
    assert map_ci(dets, n=60, seed=9, resolution=None) == pytest.approx(expected, abs=1e-9)


def test_binned_map_interval_is_calibrated_to_the_exact_one():
    rng = np.random.default_rng(12)
    dets = [random_detections(rng, int(rng.integers(300, 1500))) for _ in range(40)]
    exact = map_ci(dets, n=200, seed=0, resolution=None)
    assert map_ci(dets, n=200, seed=0, resolution=32) == pytest.approx(exact, abs=0.02)
    # Coarse bins sit visibly low (by ~0.9 here); the calibration on exact resamples closes the gap.
    assert map_ci(dets, n=200, seed=0, resolution=8, calibration=0)[0] < exact[0] - 0.5
    assert map_ci(dets, n=200, seed=0, resolution=8) == pytest.approx(exact, abs=0.1)


def test_joint_with_gt_but_no_detections_counts_zero_and_without_gt_is_left_out():
    # Joint 0: one TP of one GT (AP 100); joint 1: 2 GT, no detections (AP 0); others: no GT.
    num_gt = [1, 2] + [0] * (NUM_JOINTS - 2)
    dets = [detection_input([0], [0.9], [True], num_gt)]
    assert weighted_total_map(dets, np.ones((1, 1)))[0] == pytest.approx(50.0)


def test_no_gt_at_all_gives_nan_interval():
    dets = [detection_input([0, 1], [0.9, 0.5], [False, False], [0] * NUM_JOINTS)]
    assert all(math.isnan(v) for v in map_ci(dets, n=10))


def test_perfect_predictions_give_100_intervals_everywhere():
    frames = [({1: pose(0.0), 2: pose(4.0)}, {5: pose(0.0), 6: pose(4.0)}) for _ in range(3)]
    inputs = [tracking_input(frames) for _ in range(4)]
    dets = [detection_input(np.arange(NUM_JOINTS).repeat(6), np.linspace(1, 0.5, 90), [True] * 90, [6] * NUM_JOINTS)
            for _ in range(4)]
    objects = np.full((4, NUM_JOINTS), 6.0)
    zeros = np.zeros((4, NUM_JOINTS))
    cis = headline_cis(
        detections=dets, mot_counts=(objects, zeros, zeros, zeros),
        hota=[hota_stats(i) for i in inputs], idf1=[idf1_stats(i) for i in inputs], n=50,
    )
    assert set(cis) == {"total_map", "mota", "hota", "idf1"}
    for low_high in cis.values():
        assert low_high == pytest.approx([100.0, 100.0])


def test_no_sequences_give_nan_intervals():
    empty = np.zeros((0, NUM_JOINTS))
    for interval in (idf1_ci([]), hota_ci([]), map_ci([]), mota_ci(empty, empty, empty, empty, n=10)):
        assert all(math.isnan(v) for v in interval)
