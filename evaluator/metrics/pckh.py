"""PCKh over matched persons (the thesis's chapter-5 protocol).

For every GT person matched to a prediction by the PCKh person assignment of AP:

    PCKh_j = #{annotated joint j predicted with d <= threshold} / #{annotated joint j}

Occlusion-aware: an occluded GT joint that the matched prediction does not predict counts as
correct (a prediction outside the threshold stays wrong). Counts add up over sequences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..matching import FramePairs, matched_pairs
from ..prepare import EvalPersons
from .mergeable import Additive


@dataclass(frozen=True, eq=False)
class PckhCounts(Additive):
    """Per joint: correct joints and annotated joints of matched GT persons, (15,) int64 each."""

    correct: np.ndarray
    annotated: np.ndarray


def pckh_counts(ep: EvalPersons, pairs: FramePairs, matched_gt: np.ndarray, threshold: float, *, occlusion_aware: bool = False) -> PckhCounts:
    """Correct and annotated joints of matched GT persons."""
    matched, pair_index = matched_pairs(ep, pairs, matched_gt)
    gt_rows = matched_gt[matched]
    annotated = ep.gt_has[gt_rows]
    correct = (pairs.dist[pair_index] <= threshold) & annotated
    if occlusion_aware:
        correct |= ep.gt_occluded[gt_rows] & ~ep.pr_has[matched]
    return PckhCounts(correct.sum(axis=0).astype(np.int64), annotated.sum(axis=0).astype(np.int64))


def pckh_values(counts: PckhCounts) -> np.ndarray:
    """Per-joint PCKh in percent, 100 correct / annotated (NaN without annotated joints).

    >>> import numpy as np
    >>> pckh_values(PckhCounts(np.array([3, 0]), np.array([4, 0])))
    array([75., nan])
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts.annotated > 0, 100.0 * counts.correct / np.maximum(counts.annotated, 1), np.nan)


def pckh_total(counts: PckhCounts) -> float:
    """Total PCKh in percent: 100 sum_j correct_j / sum_j annotated_j (NaN without any).

    >>> import numpy as np
    >>> float(pckh_total(PckhCounts(np.array([3, 1]), np.array([4, 4]))))
    50.0
    """
    annotated = counts.annotated.sum()
    return 100.0 * counts.correct.sum() / annotated if annotated else float("nan")
