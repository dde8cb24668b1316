"""OKS-AP of PoseTrack sequences as mergeable per-sequence statistics.

Per sequence, the COCO matching of ``oks.py`` gives, for every kept detection (score order), its
matched / ignored flags per (area range, OKS threshold), and the number of relevant GT persons per
area range. Concatenating sequences in name order and sorting stably by score reproduces the
pooled order of one COCO evaluation over all sequences, so the merged summary equals
``oks_posetrack.posetrack_oks_ap`` on the whole collection.
"""

from __future__ import annotations

from collections.abc import Sequence as Seq
from dataclasses import dataclass

import numpy as np

from ..model import Sequence
from .oks import (
    MAX_DETECTIONS,
    OKS_THRESHOLDS,
    POSETRACK_SIGMAS,
    _accumulate,
    _evaluate_category,
    _stable_order,
    _summary,
)
from .oks_posetrack import posetrack_keypoint_sets


@dataclass(frozen=True, eq=False)
class OksStats:
    """COCO matching of one or more sequences, detections in pooled (sequence, score) order."""

    matched: np.ndarray  # (thresholds, areas, D) bool
    ignored: np.ndarray  # (thresholds, areas, D) bool
    score: np.ndarray  # (D,) float64, sorted descending within each sequence
    num_gt: np.ndarray  # (areas,) relevant GT persons

    @classmethod
    def merge(cls, items: Seq[OksStats]) -> OksStats:
        return cls(
            matched=np.concatenate([s.matched for s in items], axis=2),
            ignored=np.concatenate([s.ignored for s in items], axis=2),
            score=np.concatenate([s.score for s in items]),
            num_gt=np.sum([s.num_gt for s in items], axis=0),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"matched": self.matched, "ignored": self.ignored, "score": self.score, "num_gt": self.num_gt}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> OksStats:
        return cls(arrays["matched"], arrays["ignored"], arrays["score"], arrays["num_gt"])


def oks_sequence_stats(gt: Sequence, pred: Sequence | None) -> OksStats:
    """COCO keypoint matching of one sequence (``oks.py``: OKS = mean_k exp(-d_k^2 / (2 s^2 k_k^2))
    over labelled keypoints), kept as flags so sequences merge (``OksStats.merge``)."""
    gt_set, det_set = posetrack_keypoint_sets({gt.name: gt}, {gt.name: pred} if pred is not None else {})
    keep = np.isin(det_set.image, gt_set.image_ids)
    if not keep.all():
        from .oks import _subset_det

        det_set = _subset_det(det_set, np.flatnonzero(keep))
    matched, ignored, num_gt = _evaluate_category(gt_set, det_set, POSETRACK_SIGMAS)
    # The scores in the same pooled order as the flags (as _evaluate_category orders them).
    d_img = np.searchsorted(gt_set.image_ids, det_set.image)
    d_order = _stable_order(d_img, -det_set.score)
    d_sorted = d_img[d_order]
    starts = np.searchsorted(d_sorted, np.arange(gt_set.image_ids.size + 1))
    rank = np.arange(d_sorted.size) - starts[d_sorted] if d_sorted.size else np.zeros(0, np.intp)
    scores = det_set.score[d_order][rank < MAX_DETECTIONS]
    scores = scores[np.argsort(-scores, kind="stable")]
    return OksStats(matched, ignored, scores, num_gt)


def oks_summary(stats: OksStats) -> dict[str, float]:
    """COCO summary (percent, -1 where undefined) of merged statistics (``OksStats.merge``)."""
    order = np.argsort(-stats.score, kind="stable")
    precision, recall = _accumulate(stats.matched[..., order], stats.ignored[..., order], stats.num_gt)
    t50 = int(np.flatnonzero(OKS_THRESHOLDS == 0.5)[0])
    t75 = int(np.flatnonzero(OKS_THRESHOLDS == 0.75)[0])
    summary = {
        "AP": _summary(precision[:, :, 0]), "AP50": _summary(precision[t50, :, 0]),
        "AP75": _summary(precision[t75, :, 0]), "APm": _summary(precision[:, :, 1]),
        "APl": _summary(precision[:, :, 2]), "AR": _summary(recall[:, 0]), "AR50": _summary(recall[t50, 0]),
        "AR75": _summary(recall[t75, 0]), "ARm": _summary(recall[:, 1]), "ARl": _summary(recall[:, 2]),
    }
    return {name: (100.0 * value if value >= 0 else -1.0) for name, value in summary.items()}
