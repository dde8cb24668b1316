"""OKS-AP of PoseTrack sequences as mergeable per-sequence statistics.

Per sequence, the COCO matching of ``oks.py`` gives, for every kept detection (score order), its
matched / ignored flags per (area range, OKS threshold), and the number of relevant GT persons per
area range. Concatenating sequences in name order and sorting stably by score reproduces the
pooled order of one COCO evaluation over all sequences, so the merged summary equals
``oks.posetrack_oks_ap`` on the whole collection.
"""

from __future__ import annotations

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
    posetrack_keypoint_sets,
)


def oks_sequence_stats(gt: Sequence, pred: Sequence | None) -> dict[str, np.ndarray]:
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
    return {"oks.matched": matched, "oks.ignored": ignored, "oks.score": scores, "oks.num_gt": num_gt}


def oks_summary(records: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """COCO summary (percent, -1 where undefined) of the merged per-sequence statistics."""
    matched = np.concatenate([r["oks.matched"] for r in records], axis=2)
    ignored = np.concatenate([r["oks.ignored"] for r in records], axis=2)
    scores = np.concatenate([r["oks.score"] for r in records])
    num_gt = np.sum([r["oks.num_gt"] for r in records], axis=0)
    order = np.argsort(-scores, kind="stable")
    precision, recall = _accumulate(matched[..., order], ignored[..., order], num_gt)
    t50 = int(np.flatnonzero(OKS_THRESHOLDS == 0.5)[0])
    t75 = int(np.flatnonzero(OKS_THRESHOLDS == 0.75)[0])
    stats = {
        "AP": _summary(precision[:, :, 0]), "AP50": _summary(precision[t50, :, 0]),
        "AP75": _summary(precision[t75, :, 0]), "APm": _summary(precision[:, :, 1]),
        "APl": _summary(precision[:, :, 2]), "AR": _summary(recall[:, 0]), "AR50": _summary(recall[t50, 0]),
        "AR75": _summary(recall[t75, 0]), "ARm": _summary(recall[:, 1]), "ARl": _summary(recall[:, 2]),
    }
    return {name: (100.0 * value if value >= 0 else -1.0) for name, value in stats.items()}
