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

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry import strictly_inside
from ..joints import JOINT_NAMES
from ..model import Collection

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
AREA_LABELS = ("all", "medium", "large")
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


def _evaluate_category(gt: KeypointGroundTruth, det: KeypointDetections,
                       sigmas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


# --- PoseTrack collections -------------------------------------------------------------------


def _extent(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight box (x, y, w, h) and its area over the non-NaN points of each person (N, K, 2)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN persons give NaN, handled by callers
        x0, x1 = np.nanmin(points[:, :, 0], axis=1), np.nanmax(points[:, :, 0], axis=1)
        y0, y1 = np.nanmin(points[:, :, 1], axis=1), np.nanmax(points[:, :, 1], axis=1)
    box = np.stack([x0, y0, x1 - x0, y1 - y0], axis=1)
    return box, (x1 - x0) * (y1 - y0)


def _person_scores(person_scores: np.ndarray, joint_scores: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Annotation ``score``, else the mean score of the present joints, else 0."""
    given = np.where(present, joint_scores, np.nan)
    counts = np.count_nonzero(~np.isnan(given), axis=1)
    mean_joint = np.where(counts > 0, np.nansum(given, axis=1) / np.maximum(counts, 1), np.nan)
    return np.nan_to_num(np.where(np.isnan(person_scores), mean_joint, person_scores), nan=0.0)


def _inside_ignore_regions(points: np.ndarray, frame: np.ndarray, regions: tuple[Any, ...]) -> np.ndarray:
    """(N, K) mask of the joints strictly inside an ignore polygon of their frame."""
    inside = np.zeros(points.shape[:2], dtype=bool)
    for f in np.unique(frame).tolist():
        polygons = regions[f]
        if not polygons:
            continue
        rows = np.flatnonzero(frame == f)
        flat = points[rows].reshape(-1, 2)
        hit = np.zeros(flat.shape[0], dtype=bool)
        for polygon in polygons:
            hit |= strictly_inside(flat, polygon)
        inside[rows] = hit.reshape(rows.size, -1)
    return inside


def posetrack_keypoint_sets(gt: Collection, pred: Collection) -> tuple[KeypointGroundTruth, KeypointDetections]:
    """COCO-style GT and detections of PoseTrack collections (labeled GT frames only).

    Images are the labeled frames of the GT sequences (name order, then frame order), numbered
    0, 1, ...; predicted frames are aligned to them by image id, frames of other ids are dropped.
    GT area: the person box (w * h) when the file gives one, else the extent of the labeled
    joints (COCO's segment area does not exist in PoseTrack, so OKS is looser than on COCO for the
    same pixel error). Detection area: the extent of the predicted joints (pycocotools' rule).
    GT ignore regions remove the GT and predicted joints strictly inside them (the PoseTrack
    protocols' rule); a GT person left without joints is ignored (COCO's ``num_keypoints == 0``),
    a predicted person left without joints is dropped.
    """
    g_parts, d_parts = [], []
    next_image = 0
    for name in sorted(gt):
        seq = gt[name]
        labeled = np.flatnonzero(seq.is_labeled)
        image_of_frame = np.full(seq.num_frames, -1, dtype=np.int64)
        image_of_frame[labeled] = next_image + np.arange(labeled.size)
        next_image += labeled.size
        g_img = image_of_frame[seq.person_frame]
        keep = g_img >= 0
        labeled_joints = seq.visibility[keep] > 0
        ext_box, ext_area = _extent(np.where(labeled_joints[..., None], seq.keypoints[keep], np.nan))
        box = seq.boxes[keep]
        has_box = np.isfinite(box).all(axis=1) & (box[:, 2] > 0) & (box[:, 3] > 0)
        area = np.where(has_box, box[:, 2] * box[:, 3], ext_area)
        bbox = np.where(has_box[:, None], box, ext_box)
        vis = labeled_joints & ~_inside_ignore_regions(seq.keypoints[keep], seq.person_frame[keep], seq.ignore_regions)
        kp = np.concatenate([np.nan_to_num(seq.keypoints[keep]), vis[..., None].astype(np.float64) * 2], axis=2)
        g_parts.append((g_img[keep], kp, vis.sum(axis=1), np.nan_to_num(area), np.nan_to_num(bbox)))
        p = pred.get(name)
        if p is None or p.num_persons == 0:
            continue
        # Same frame alignment as the PCKh metrics (image id, else frame id, else file name).
        from ..prepare import align_frames

        pred_of_gt, _ = align_frames(seq, p, "image")
        aligned = labeled[pred_of_gt[labeled] >= 0]
        p_gt_frame = np.full(p.num_frames, -1, dtype=np.int64)
        p_gt_frame[pred_of_gt[aligned]] = aligned
        d_frame = p_gt_frame[p.person_frame]
        rows = np.flatnonzero(d_frame >= 0)
        points = p.keypoints[rows].copy()
        points[_inside_ignore_regions(points, d_frame[rows], seq.ignore_regions)] = np.nan
        present = ~np.isnan(points[:, :, 0])
        has_joints = present.any(axis=1)
        rows, points, present = rows[has_joints], points[has_joints], present[has_joints]
        _, d_area = _extent(points)
        scores = _person_scores(p.person_scores[rows], p.joint_scores[rows], present)
        d_parts.append((image_of_frame[d_frame[rows]], points, scores, np.nan_to_num(d_area)))
    k = POSETRACK_SIGMAS.size
    if g_parts:
        image, kp, num_kp, area, bbox = (np.concatenate(col) for col in zip(*g_parts))
    else:
        image, kp, num_kp = np.zeros(0, np.int64), np.zeros((0, k, 3)), np.zeros(0, np.int64)
        area, bbox = np.zeros(0), np.zeros((0, 4))
    gt_set = KeypointGroundTruth(
        image_ids=np.arange(next_image, dtype=np.int64), category_ids=np.array([1], dtype=np.int64),
        image=image.astype(np.int64), category=np.ones(image.size, dtype=np.int64), keypoints=kp,
        num_keypoints=num_kp.astype(np.int64), area=area, bbox=bbox, iscrowd=np.zeros(image.size, dtype=bool),
    )
    if d_parts:
        d_image, d_kp, d_score, d_area = (np.concatenate(col) for col in zip(*d_parts))
    else:
        d_image, d_kp, d_score, d_area = np.zeros(0, np.int64), np.zeros((0, k, 2)), np.zeros(0), np.zeros(0)
    det_set = KeypointDetections(
        image=d_image.astype(np.int64), category=np.ones(d_image.size, dtype=np.int64), keypoints=d_kp,
        score=d_score, area=d_area,
    )
    return gt_set, det_set


def posetrack_oks_ap(gt: Collection, pred: Collection, sigmas: np.ndarray = POSETRACK_SIGMAS) -> dict[str, Any]:
    """OKS-AP / AR summary (percent) of PoseTrack collections with the 15 PoseTrack joints.

    Uses :data:`POSETRACK_SIGMAS` (COCO's for shared joints; head_bottom 0.08, head_top 0.06) and
    the areas and ignore-region rule of :func:`posetrack_keypoint_sets`. -1 where undefined.
    """
    gt_set, det_set = posetrack_keypoint_sets(gt, pred)
    stats = coco_keypoint_eval(gt_set, det_set, sigmas).stats
    return {name: (100.0 * value if value >= 0 else -1.0) for name, value in stats.items()}
