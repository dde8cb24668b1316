"""Every bootstrap interval follows the protocol of its point value (issue 16.6).

With every resampling weight 1, the statistic an interval resamples equals the reported value,
in both protocols, for every bootstrapped metric, on every conformance case.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from conftest import DATA_ROOT, data_path
from metric_builders import detection_input

from evaluator.evaluate import evaluate, merge_stats, sequence_stats
from evaluator.formats import load_collection
from evaluator.joints import NUM_JOINTS
from evaluator.metrics.average_precision import average_precision, merge_detections, nanmean_total
from evaluator.metrics.bootstrap import headline_values, resample_weights, weighted_total_map
from evaluator.results import bootstrap_inputs, finalize

CASES = sorted(d for d in os.listdir(DATA_ROOT / "poseval") if (DATA_ROOT / "poseval" / d / "gt").is_dir())
REPORTED = {
    "total_map": ("pose_estimation", "ap", "total"),
    "mota": ("pose_tracking", "mota", "total"),
    "hota": ("pose_tracking", "hota", "hota", "total"),
    "idf1": ("pose_tracking", "idf1", "idf1", "total"),
}


def _load(case: str):
    folder = data_path("poseval", case)
    gt, _ = load_collection(folder / "gt", "gt")
    pred, _ = load_collection(folder / "pred", "pred")
    return gt, pred


def _reported(result: dict, path: tuple[str, ...]) -> float:
    for key in path:
        result = result[key]
    return math.nan if result is None else result


@pytest.mark.parametrize("protocol", ["posetrack", "poseval"])
@pytest.mark.parametrize("case", CASES)
def test_unit_weights_reproduce_every_reported_headline(case, protocol):
    gt, pred = _load(case)
    stats = merge_stats([sequence_stats(gt[n], pred.get(n), protocol=protocol) for n in sorted(gt)])
    result = finalize(stats, bootstrap=0)
    values = headline_values(np.ones((1, len(stats.names))), **bootstrap_inputs(stats))
    assert set(values) == set(REPORTED)
    for metric, path in REPORTED.items():
        want = _reported(result, path)
        got = float(values[metric][0])
        assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, rel=1e-12, abs=1e-9), (
            f"{case} {protocol} {metric}: statistic {got}, reported {want}"
        )


def test_poseval_interval_brackets_its_value_where_the_posetrack_rules_did_not():
    # missing_scores: every predicted joint has poseval's fallback score, so AP is all ties, which
    # poseval breaks by argsort order; the posetrack rules gave [53.6, 62.8] around mAP 60.0.
    gt, pred = _load("missing_scores")
    result = evaluate(gt, pred, protocol="poseval", bootstrap=200, seed=3)
    low, high = result["ci95"]["total_map"]
    assert low <= result["pose_estimation"]["ap"]["total"] <= high


def test_argsort_weighted_map_equals_poseval_ap_of_the_resampled_concatenation():
    # Distinct scores: poseval's order of a concatenation of repeats puts the copies of a detection
    # next to each other, which is what the weighted ranking assumes.
    rng = np.random.default_rng(4)
    dets = []
    for _ in range(6):
        size = int(rng.integers(0, 60))
        joint = rng.integers(0, NUM_JOINTS - 3, size)  # the last joints never detected: AP 0 under poseval
        score = rng.random(size)
        is_tp = rng.random(size) < score
        num_gt = np.bincount(joint[is_tp], minlength=NUM_JOINTS) + rng.integers(0, 2, NUM_JOINTS)
        dets.append(detection_input(joint, score, is_tp, num_gt))
    weights = resample_weights(6, n=15, seed=2)
    values = weighted_total_map(dets, weights, ties="argsort")
    for b in range(15):
        repeated = [d for s, d in enumerate(dets) for _ in range(int(weights[b, s]))]
        with np.errstate(invalid="ignore", divide="ignore"):
            expected = nanmean_total(average_precision(merge_detections(repeated), ties="argsort").ap)
        assert values[b] == pytest.approx(expected, abs=1e-9)


def test_argsort_scores_a_joint_without_detections_zero_even_without_gt():
    num_gt = [1] + [0] * (NUM_JOINTS - 1)
    dets = [detection_input([0, 1], [0.9, 0.5], [True, False], num_gt)]
    # joint 0: AP 100; joint 1: detections without GT (NaN); joints 2..14: no detections (0).
    assert weighted_total_map(dets, np.ones((1, 1)), ties="argsort")[0] == pytest.approx(100.0 / 14)
    assert weighted_total_map(dets, np.ones((1, 1)), ties="grouped")[0] == pytest.approx(100.0)
