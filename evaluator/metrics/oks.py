"""OKS-based keypoint AP: the COCO keypoint evaluation, vectorised, and its PoseTrack variant.

Object keypoint similarity of a detection d and a GT person g with area s and per-keypoint
constants k_i = 2 sigma_i, over the GT's labeled keypoints (v_i > 0):

    OKS = mean_i exp(-e_i),   e_i = ((x_i^d - x_i^g)^2 + (y_i^d - y_i^g)^2) / k_i^2 / (s + eps) / 2

(eps = np.spacing(1)). A GT without labeled keypoints uses, for every keypoint, the distance of the
detected point to the box [x - w, x + 2w] x [y - h, y + 2h] around its bbox (pycocotools' rule).

Evaluation, phase by phase as pycocotools' COCOeval (``iouType="keypoints"``):

* evaluate: per image and category, detections sorted by score (stable) and cut to maxDets = 20;
  GT persons are ignored when ``iscrowd`` or ``num_keypoints == 0``, and per area range
  (all [0, 1e10], medium [32^2, 96^2], large [96^2, 1e10]) when their area is outside it. For each
  OKS threshold t in {0.50, 0.55, ..., 0.95}, detections in score order greedily take the free GT
  (crowd GTs stay free) with the highest OKS >= t, non-ignored GTs first, ties to the later GT. A
  detection matched to an ignored GT, or unmatched with an area outside the range, is ignored.
* accumulate: detections of all images pooled and sorted by score (stable); per threshold
  precision p_k = TP_k / (TP_k + FP_k + eps), recall r_k = TP_k / #non-ignored GT; precision made
  monotone from the right and read at the 101 recall points 0, 0.01, ..., 1 (first k with
  r_k >= r; 0 past the last detection); recall = final r.
* summarize: AP = mean precision over thresholds and recall points (entries of categories without
  GT left out), AP50 / AP75 at one threshold, APm / APl per area range, AR* likewise from recall.

The implementation runs the greedy matching once per detection rank (at most 20 steps), each step
vectorised over all images, thresholds and area ranges, and matches pycocotools to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..joints import JOINT_NAMES

# COCO's 17 keypoint sigmas (pycocotools Params.kpt_oks_sigmas), in COCO keypoint order.
COCO_SIGMAS = np.array(
    [0.26, 0.25, 0.25, 0.35, 0.35, 0.79, 0.79, 0.72, 0.72, 0.62, 0.62, 1.07, 1.07, 0.87, 0.87, 0.89, 0.89]
) / 10.0

COCO_KEYPOINTS = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)

# PoseTrack's 15 joints (internal order): COCO's sigma for every joint COCO shares; head_bottom and
# head_top have no COCO counterpart and take OpenPifPaf's PoseTrack values (0.08 and 0.06): both
# points are defined less sharply than facial keypoints (the neck base, the top of the head).
_HEAD_SIGMAS = {"head_bottom": 0.08, "head_top": 0.06}
POSETRACK_SIGMAS = np.array(
    [_HEAD_SIGMAS[name] if name in _HEAD_SIGMAS else COCO_SIGMAS[COCO_KEYPOINTS.index(name)] for name in JOINT_NAMES]
)

# Same expressions as pycocotools' Params, so the thresholds are bit-identical.
OKS_THRESHOLDS = np.linspace(0.5, 0.95, int(np.round((0.95 - 0.5) / 0.05)) + 1, endpoint=True)
RECALL_POINTS = np.linspace(0.0, 1.00, int(np.round((1.00 - 0.0) / 0.01)) + 1, endpoint=True)
AREA_RANGES = np.array([[0**2, 1e5**2], [32**2, 96**2], [96**2, 1e5**2]])
MAX_DETECTIONS = 20
STAT_NAMES = ("AP", "AP50", "AP75", "APm", "APl", "AR", "AR50", "AR75", "ARm", "ARl")


@dataclass(frozen=True, eq=False)
class KeypointGroundTruth:
    """GT persons of a keypoint benchmark (COCO annotations), flat arrays."""

    image_ids: np.ndarray  # (I,) int64, every evaluated image (sorted, unique)
    category_ids: np.ndarray  # (C,) int64, evaluated categories (sorted, unique)
    image: np.ndarray  # (N,) int64 image id
    category: np.ndarray  # (N,) int64
    keypoints: np.ndarray  # (N, K, 3) float64 x, y, v
    num_keypoints: np.ndarray  # (N,) int64, COCO's ``num_keypoints`` (0 => ignored)
    area: np.ndarray  # (N,) float64
    bbox: np.ndarray  # (N, 4) float64 x, y, w, h
    iscrowd: np.ndarray  # (N,) bool


@dataclass(frozen=True, eq=False)
class KeypointDetections:
    """Detected persons (COCO results), flat arrays in file order."""

    image: np.ndarray  # (D,) int64 image id
    category: np.ndarray  # (D,) int64
    keypoints: np.ndarray  # (D, K, 2) float64 x, y; NaN where the method gives no point
    score: np.ndarray  # (D,) float64
    area: np.ndarray  # (D,) float64 (box area, else keypoint extent, as pycocotools' loadRes)


@dataclass(frozen=True, eq=False)
class KeypointEvaluation:
    """COCOeval's ``precision`` (T, R, C, A), ``recall`` (T, C, A) (-1 where undefined) and stats."""

    precision: np.ndarray
    recall: np.ndarray
    stats: dict[str, float]


def oks_pairs(
    gt: KeypointGroundTruth, gt_rows: np.ndarray, det: KeypointDetections, det_rows: np.ndarray, sigmas: np.ndarray
) -> np.ndarray:
    """OKS of each (gt_rows[i], det_rows[i]) pair (formula in the module docstring)."""
    variances = (2 * sigmas) ** 2
    g = gt.keypoints[gt_rows]  # (P, K, 3)
    d = det.keypoints[det_rows]  # (P, K, 2)
    labeled = g[:, :, 2] > 0
    num_labeled = labeled.sum(axis=1)
    box = gt.bbox[gt_rows]
    dx, dy = d[:, :, 0] - g[:, :, 0], d[:, :, 1] - g[:, :, 1]
    unlabeled_gt = num_labeled == 0
    if unlabeled_gt.any():
        x0 = (box[:, 0] - box[:, 2])[:, None]
        x1 = (box[:, 0] + box[:, 2] * 2)[:, None]
        y0 = (box[:, 1] - box[:, 3])[:, None]
        y1 = (box[:, 1] + box[:, 3] * 2)[:, None]
        out_x = np.maximum(0, x0 - d[:, :, 0]) + np.maximum(0, d[:, :, 0] - x1)
        out_y = np.maximum(0, y0 - d[:, :, 1]) + np.maximum(0, d[:, :, 1] - y1)
        dx = np.where(unlabeled_gt[:, None], out_x, dx)
        dy = np.where(unlabeled_gt[:, None], out_y, dy)
    e = (dx**2 + dy**2) / variances / (gt.area[gt_rows] + np.spacing(1))[:, None] / 2
    # A missing detected point (NaN) contributes exp(-inf) = 0.
    similarity = np.nan_to_num(np.exp(-e), nan=0.0)
    used = np.where(unlabeled_gt[:, None], True, labeled)
    return (similarity * used).sum(axis=1) / used.sum(axis=1)


def _stable_order(*keys: np.ndarray) -> np.ndarray:
    """Indices sorting by keys[0], then keys[1], ...; input order kept for ties."""
    order = np.arange(keys[0].size)
    for key in reversed(keys):
        order = order[np.argsort(key[order], kind="stable")]
    return order


def _evaluate_category(
    gt: KeypointGroundTruth, det: KeypointDetections, sigmas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matching of one category: per area range and threshold, the pooled detections' flags."""
    images = gt.image_ids
    num_images = images.size
    g_img = np.searchsorted(images, gt.image)
    g_order = _stable_order(g_img)  # file order within each image
    g_img = g_img[g_order]
    g_start = np.searchsorted(g_img, np.arange(num_images + 1))
    g_rank = np.arange(g_img.size) - g_start[g_img]
    num_g = np.diff(g_start)
    width_g = max(int(num_g.max(initial=0)), 1)

    d_img = np.searchsorted(images, det.image)
    d_order = _stable_order(d_img, -det.score)
    d_img = d_img[d_order]
    d_start = np.searchsorted(d_img, np.arange(num_images + 1))
    d_rank = np.arange(d_img.size) - d_start[d_img]
    kept = d_rank < MAX_DETECTIONS
    d_order, d_img, d_rank = d_order[kept], d_img[kept], d_rank[kept]
    width_d = max(int(d_rank.max(initial=-1)) + 1, 1)

    # OKS of every (detection, GT) pair of an image, scattered into (image, det rank, GT rank).
    per_det = num_g[d_img]
    pair_det = np.repeat(np.arange(d_img.size), per_det)
    offsets = np.arange(pair_det.size) - np.repeat(np.cumsum(per_det) - per_det, per_det)
    pair_gt = g_start[d_img[pair_det]] + offsets
    ious = np.full((num_images, width_d, width_g), -np.inf)
    if pair_det.size:
        oks = oks_pairs(gt, g_order[pair_gt], det, d_order[pair_det], sigmas)
        ious[d_img[pair_det], d_rank[pair_det], g_rank[pair_gt]] = oks

    num_areas, num_thr = AREA_RANGES.shape[0], OKS_THRESHOLDS.size
    g_valid = np.zeros((num_images, width_g), dtype=bool)
    g_valid[g_img, g_rank] = True
    g_area = np.zeros((num_images, width_g))
    g_area[g_img, g_rank] = gt.area[g_order]
    crowd = np.zeros((num_images, width_g), dtype=bool)
    crowd[g_img, g_rank] = gt.iscrowd[g_order]
    base_ignore = np.zeros((num_images, width_g), dtype=bool)
    base_ignore[g_img, g_rank] = gt.iscrowd[g_order] | (gt.num_keypoints[g_order] == 0)
    lo, hi = AREA_RANGES[:, 0][:, None, None], AREA_RANGES[:, 1][:, None, None]
    g_ignore = base_ignore[None] | (g_area[None] < lo) | (g_area[None] > hi)  # (A, I, G)

    d_valid = np.zeros((num_images, width_d), dtype=bool)
    d_valid[d_img, d_rank] = True
    d_area = np.zeros((num_images, width_d))
    d_area[d_img, d_rank] = det.area[d_order]
    d_outside = (d_area[None] < lo) | (d_area[None] > hi)  # (A, I, D)

    thresholds = np.minimum(OKS_THRESHOLDS, 1 - 1e-10)[None, :, None, None]
    gt_taken = np.zeros((num_areas, num_thr, num_images, width_g), dtype=bool)
    det_matched = np.zeros((num_areas, num_thr, num_images, width_d), dtype=bool)
    det_ignored = np.zeros_like(det_matched)
    g_columns = np.arange(width_g)
    ignore_4d = g_ignore[:, None]
    for r in range(width_d):
        iou = ious[:, r, :][None, None]  # (1, 1, I, G)
        candidate = (~gt_taken | crowd) & (iou >= thresholds) & g_valid
        preferred = candidate & ~ignore_4d
        has_preferred = preferred.any(axis=-1, keepdims=True)
        usable = np.where(has_preferred, preferred, candidate)
        key = np.where(usable, iou, -np.inf)
        best = width_g - 1 - np.argmax(key[..., ::-1], axis=-1)  # the later GT wins ties
        matched = usable.any(axis=-1) & d_valid[:, r]
        gt_taken |= matched[..., None] & (g_columns == best[..., None])
        det_matched[..., r] = matched
        best_ignored = np.take_along_axis(np.broadcast_to(ignore_4d, usable.shape), best[..., None], axis=-1)[..., 0]
        det_ignored[..., r] = matched & best_ignored
    det_ignored |= ~det_matched & d_outside[:, None]

    # Pool detections of all images: (image, rank) order, then a stable sort by score.
    flat_scores = det.score[d_order]
    pooled = np.argsort(-flat_scores, kind="stable")
    matched_flat = det_matched[:, :, d_img, d_rank][..., pooled]  # (A, T, N)
    ignored_flat = det_ignored[:, :, d_img, d_rank][..., pooled]
    num_relevant_gt = (~g_ignore & g_valid[None]).sum(axis=(1, 2))  # (A,)
    return matched_flat, ignored_flat, num_relevant_gt


def _accumulate(matched: np.ndarray, ignored: np.ndarray, num_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per (threshold, area): precision at the recall points and final recall (-1 if no GT)."""
    num_areas, num_thr, num_det = matched.shape
    precision = -np.ones((num_thr, RECALL_POINTS.size, num_areas))
    recall = -np.ones((num_thr, num_areas))
    tp_sum = np.cumsum(matched & ~ignored, axis=2).astype(float)
    fp_sum = np.cumsum(~matched & ~ignored, axis=2).astype(float)
    for a in range(num_areas):
        if num_gt[a] == 0:
            continue
        for t in range(num_thr):
            tp, fp = tp_sum[a, t], fp_sum[a, t]
            rc = tp / num_gt[a]
            pr = tp / (fp + tp + np.spacing(1))
            recall[t, a] = rc[-1] if num_det else 0
            pr = np.maximum.accumulate(pr[::-1])[::-1] if num_det else pr
            idx = np.searchsorted(rc, RECALL_POINTS, side="left")
            q = np.zeros(RECALL_POINTS.size)
            inside = idx < num_det
            q[inside] = pr[idx[inside]]
            precision[t, :, a] = q
    return precision, recall


def _summary(values: np.ndarray) -> float:
    valid = values[values > -1]
    return float(np.mean(valid)) if valid.size else -1.0


def coco_keypoint_eval(
    gt: KeypointGroundTruth, det: KeypointDetections, sigmas: np.ndarray = COCO_SIGMAS
) -> KeypointEvaluation:
    """COCO keypoint AP/AR (fractions; -1 where undefined, as pycocotools) for all categories."""
    sigmas = np.asarray(sigmas, dtype=np.float64)
    if gt.keypoints.shape[1] != sigmas.size or det.keypoints.shape[1] != sigmas.size:
        raise ValueError(
            f"keypoint count mismatch: GT {gt.keypoints.shape[1]}, detections {det.keypoints.shape[1]}, "
            f"sigmas {sigmas.size}"
        )
    num_thr, num_areas, num_cat = OKS_THRESHOLDS.size, AREA_RANGES.shape[0], gt.category_ids.size
    precision = -np.ones((num_thr, RECALL_POINTS.size, num_cat, num_areas))
    recall = -np.ones((num_thr, num_cat, num_areas))
    in_images = np.isin(det.image, gt.image_ids)
    for c, category in enumerate(gt.category_ids.tolist()):
        g_rows = np.flatnonzero(gt.category == category)
        d_rows = np.flatnonzero((det.category == category) & in_images)
        gt_c = _subset_gt(gt, g_rows)
        det_c = _subset_det(det, d_rows)
        matched, ignored, num_gt = _evaluate_category(gt_c, det_c, sigmas)
        precision[:, :, c, :], recall[:, c, :] = _accumulate(matched, ignored, num_gt)
    t50, t75 = int(np.flatnonzero(OKS_THRESHOLDS == 0.5)[0]), int(np.flatnonzero(OKS_THRESHOLDS == 0.75)[0])
    all_, medium, large = 0, 1, 2
    stats = {
        "AP": _summary(precision[:, :, :, all_]),
        "AP50": _summary(precision[t50, :, :, all_]),
        "AP75": _summary(precision[t75, :, :, all_]),
        "APm": _summary(precision[:, :, :, medium]),
        "APl": _summary(precision[:, :, :, large]),
        "AR": _summary(recall[:, :, all_]),
        "AR50": _summary(recall[t50, :, all_]),
        "AR75": _summary(recall[t75, :, all_]),
        "ARm": _summary(recall[:, :, medium]),
        "ARl": _summary(recall[:, :, large]),
    }
    return KeypointEvaluation(precision=precision, recall=recall, stats=stats)


def _subset_gt(gt: KeypointGroundTruth, rows: np.ndarray) -> KeypointGroundTruth:
    return KeypointGroundTruth(
        image_ids=gt.image_ids, category_ids=gt.category_ids, image=gt.image[rows], category=gt.category[rows],
        keypoints=gt.keypoints[rows], num_keypoints=gt.num_keypoints[rows], area=gt.area[rows],
        bbox=gt.bbox[rows], iscrowd=gt.iscrowd[rows],
    )


def _subset_det(det: KeypointDetections, rows: np.ndarray) -> KeypointDetections:
    return KeypointDetections(
        image=det.image[rows], category=det.category[rows], keypoints=det.keypoints[rows],
        score=det.score[rows], area=det.area[rows],
    )
