"""PCKh over matched persons (the thesis's chapter-5 protocol).

For every GT person matched to a prediction by the PCKh person assignment of AP:

    PCKh_j = #{annotated joint j predicted with d <= threshold} / #{annotated joint j}

Occlusion-aware: an occluded GT joint that the matched prediction does not predict counts as
correct (a prediction outside the threshold stays wrong). Counts add up over sequences.
"""

from __future__ import annotations

import numpy as np

from ..matching import FramePairs, matched_pairs
from ..prepare import EvalPersons


def pckh_counts(ep: EvalPersons, pairs: FramePairs, matched_gt: np.ndarray, threshold: float, *, occlusion_aware: bool = False) -> np.ndarray:
    """(2, 15): correct joints, annotated joints of matched GT persons."""
    matched, pair_index = matched_pairs(ep, pairs, matched_gt)
    gt_rows = matched_gt[matched]
    annotated = ep.gt_has[gt_rows]
    correct = (pairs.dist[pair_index] <= threshold) & annotated
    if occlusion_aware:
        correct |= ep.gt_occluded[gt_rows] & ~ep.pr_has[matched]
    return np.stack([correct.sum(axis=0), annotated.sum(axis=0)]).astype(np.int64)


def pckh_values(counts: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts[1] > 0, 100.0 * counts[0] / np.maximum(counts[1], 1), np.nan)
