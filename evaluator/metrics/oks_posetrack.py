"""OKS-AP of PoseTrack collections: COCO-style keypoint sets of PoseTrack GT and predictions
(labeled frames, person areas, ignore regions) evaluated by :func:`.oks.coco_keypoint_eval`."""

from __future__ import annotations

import warnings

import numpy as np

from ..geometry import strictly_inside
from ..model import Collection
from .oks import POSETRACK_SIGMAS, KeypointDetections, KeypointGroundTruth, coco_keypoint_eval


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


def _inside_ignore_regions(points: np.ndarray, frame: np.ndarray, regions: tuple) -> np.ndarray:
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


def posetrack_oks_ap(gt: Collection, pred: Collection, sigmas: np.ndarray = POSETRACK_SIGMAS) -> dict:
    """OKS-AP / AR summary (percent) of PoseTrack collections with the 15 PoseTrack joints.

    Uses :data:`POSETRACK_SIGMAS` (COCO's for shared joints; head_bottom 0.08, head_top 0.06) and
    the areas and ignore-region rule of :func:`posetrack_keypoint_sets`. -1 where undefined.
    """
    gt_set, det_set = posetrack_keypoint_sets(gt, pred)
    stats = coco_keypoint_eval(gt_set, det_set, sigmas).stats
    return {name: (100.0 * value if value >= 0 else -1.0) for name, value in stats.items()}
