"""Per-joint average precision of scored joint detections (PoseTrack mAP).

For one joint with detections sorted by descending score, TP_k / FP_k the cumulative counts:
precision_k = TP_k / k, recall_k = TP_k / N_gt, and (VOC all-points interpolation)

    AP = sum_i (r_i - r_{i-1}) * max_{k >= i} p_k

over the points where recall changes. Returned in percent: AP, and precision and recall at the
lowest score (all detections kept).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..joints import NUM_JOINTS
from .inputs import DetectionInput


@dataclass(frozen=True)
class APResult:
    ap: np.ndarray  # (15,) percent, NaN where undefined
    precision: np.ndarray  # (15,)
    recall: np.ndarray  # (15,)
    num_gt: np.ndarray  # (15,)
    num_detections: np.ndarray  # (15,)


def merge_detections(inputs: list[DetectionInput]) -> DetectionInput:
    """Concatenate in the given (sequence) order; counts add up (``DetectionInput.merge``)."""
    return DetectionInput.merge(inputs)


def voc_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC all-points interpolated AP (a fraction), as poseval's ``VOCap`` computes it:

        AP = sum_i (r_i - r_{i-1}) * max_{k >= i} p_k     over the points where recall changes

    >>> import numpy as np
    >>> voc_ap(np.array([0.5, 0.5, 1.0]), np.array([1.0, 0.5, 2 / 3]))  # TP, FP, TP of 2 GT
    0.8333333333333333
    """
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    i = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    return float(np.sum((mrec[i] - mrec[i - 1]) * mpre[i]))


def _poseval_curve(scores: np.ndarray, labels: np.ndarray, num_gt: float) -> tuple[np.ndarray, np.ndarray]:
    # Exactly poseval's computeRPC: its (unstable) argsort, reversed; ties follow that order.
    order = np.array(scores).argsort()[::-1]
    tp = np.cumsum(labels[order] == 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = 1.0 * tp / np.float64(num_gt)
    precision = 1.0 * tp / np.arange(1, len(order) + 1)
    return precision, recall


def _grouped_curve(scores: np.ndarray, labels: np.ndarray, num_gt: float) -> tuple[np.ndarray, np.ndarray]:
    # Equal scores are one threshold: keep only the last point of each tied run.
    order = np.argsort(-scores, kind="stable")
    sorted_scores = scores[order]
    tp = np.cumsum(labels[order])
    last = np.flatnonzero(np.append(sorted_scores[1:] != sorted_scores[:-1], True))
    tp = tp[last]
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = tp / np.float64(num_gt)
    precision = tp / (last + 1.0)
    return precision, recall


def average_precision(detections: DetectionInput, *, ties: str = "grouped") -> APResult:
    """Per-joint AP, precision and recall in percent.

    ``ties="argsort"`` reproduces poseval (order-dependent ties; a joint without detections has
    AP = precision = recall = 0 even without GT); ``ties="grouped"`` is order-free and leaves
    undefined values NaN: AP and recall without GT, precision without detections.
    Per joint, detections by descending score: precision_k = TP_k / k, recall_k = TP_k / N_gt,
    AP = ``voc_ap(recall, precision)``.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import DetectionInput
    >>> num_gt = np.zeros(15, np.int64); num_gt[0] = 2  # joint 0: 2 GT joints; scores 0.9 (TP), 0.8 (FP), 0.7 (TP)
    >>> det = DetectionInput(np.zeros(3, np.intp), np.array([0.9, 0.8, 0.7]), np.array([True, False, True]), num_gt)
    >>> result = average_precision(det)
    >>> float(result.ap[0]), float(result.precision[0]), float(result.recall[0])
    (83.33333333333333, 66.66666666666666, 100.0)
    >>> bool(np.isnan(result.ap[1]))  # no GT: undefined, left out of the Total
    True
    """
    ap = np.full(NUM_JOINTS, np.nan)
    precision = np.full(NUM_JOINTS, np.nan)
    recall = np.full(NUM_JOINTS, np.nan)
    order = np.argsort(detections.joint, kind="stable")
    joints = detections.joint[order]
    bounds = np.searchsorted(joints, np.arange(NUM_JOINTS + 1))
    counts = np.diff(bounds)
    for j in range(NUM_JOINTS):
        rows = order[bounds[j] : bounds[j + 1]]
        n_gt = detections.num_gt[j]
        if ties == "argsort":
            if rows.size == 0:
                ap[j] = precision[j] = recall[j] = 0.0
                continue
            prec, rec = _poseval_curve(detections.score[rows], detections.is_tp[rows].astype(np.int8), n_gt)
            with np.errstate(invalid="ignore"):
                ap[j] = voc_ap(rec, prec) * 100
            precision[j] = prec[-1] * 100
            recall[j] = rec[-1] * 100
            continue
        if rows.size == 0:
            if n_gt > 0:
                ap[j], recall[j] = 0.0, 0.0
            continue
        prec, rec = _grouped_curve(detections.score[rows], detections.is_tp[rows], n_gt)
        precision[j] = prec[-1] * 100
        if n_gt > 0:
            ap[j] = voc_ap(rec, prec) * 100
            recall[j] = rec[-1] * 100
    return APResult(ap, precision, recall, detections.num_gt.copy(), counts.astype(np.int64))


def nanmean_total(values: np.ndarray) -> float:
    """Total = mean over joints with a defined value (NaN when none), as poseval does:
    Total = sum_{j defined} v_j / #{j defined}.

    >>> import numpy as np
    >>> nanmean_total(np.array([80.0, np.nan, 60.0]))
    70.0
    """
    finite = values[~np.isnan(values)]
    return float(finite.mean()) if finite.size else float("nan")


def joint_totals(values: np.ndarray) -> np.ndarray:
    """``nanmean_total`` over the last axis of (..., 15) values, for many rows at once.

    The same mean; only the summation order differs (undefined joints are added as zeros in
    place), so results agree with ``nanmean_total`` to the last bit or two.

    >>> import numpy as np
    >>> joint_totals(np.array([[80.0, np.nan, 60.0], [np.nan, np.nan, np.nan]]))
    array([70., nan])
    """
    defined = np.isfinite(values)
    counted = np.where(defined.any(axis=-1), defined.sum(axis=-1), np.nan)
    return np.where(defined, values, 0.0).sum(axis=-1) / counted
