"""The PoseTrack21 kit's view of a (GT, prediction) sequence pair, for its keypoint HOTA.

The kit (PoseTrack21 ``eval/posetrack21``, ``trackeval/datasets/posetrack.py``) has its own rules,
independent of this project's protocols; they are reproduced here:

- evaluated frames: the GT frames flagged ``is_labeled`` (predictions are taken from the frame of
  the same image id; a GT frame without one has no predictions);
- persons: every GT and predicted person of those frames, in file order, box-only persons (no
  keypoints) included: they are rows / columns of the frame's matching matrices;
- a keypoint counts (GT or prediction alike) when x > 0 and y > 0; visibility flags and
  scores are not read;
- in a frame with ignore regions, a keypoint strictly inside a region is removed; a person all of
  whose 15 points are inside is dropped, then a person whose every point has x <= 0 and y <= 0;
- the head size of a GT person is 0.6 x the diagonal of its ``bbox_head``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import head_sizes, strictly_inside
from .joints import NUM_JOINTS
from .model import Sequence
from .prepare import align_frames


@dataclass(frozen=True, eq=False)
class KitFrame:
    """One evaluated frame: GT rows and predicted columns of the kit's matrices."""

    gt_xy: np.ndarray  # (G, 15, 2), 0 where the file has no point
    gt_ids: np.ndarray  # (G,) int64 track ids
    gt_head: np.ndarray  # (G,) head size
    pr_xy: np.ndarray  # (P, 15, 2)
    pr_ids: np.ndarray  # (P,) int64 track ids


def _ignore(xy: np.ndarray, polygons) -> tuple[np.ndarray, np.ndarray]:
    """Points removed (set to 0) and persons kept, as the kit treats a frame with ignore regions."""
    points = xy.reshape(-1, 2)
    flat = np.zeros(points.shape[0], bool)
    for polygon in polygons:
        flat |= strictly_inside(points, polygon)
    inside = flat.reshape(xy.shape[0], NUM_JOINTS)
    out = np.where(inside[:, :, None], 0.0, xy)
    keep = ~inside.all(axis=1) & ~((out[:, :, 0] <= 0) & (out[:, :, 1] <= 0)).all(axis=1)
    return out, np.asarray(keep, dtype=bool)


def kit_frames(gt: Sequence, pred: Sequence | None) -> list[KitFrame]:
    """The kit's evaluated frames of a sequence pair (see the module docstring)."""
    gt_slices = gt.frame_slices()
    gt_xy_all = np.nan_to_num(gt.keypoints, nan=0.0)
    gt_head_all = head_sizes(gt.head_boxes)
    if pred is not None:
        pred_of_gt, _ = align_frames(gt, pred, "image")
        pr_slices = pred.frame_slices()
        pr_xy_all = np.nan_to_num(pred.keypoints, nan=0.0)
    frames = []
    for f in np.flatnonzero(gt.is_labeled):
        g = slice(gt_slices[f], gt_slices[f + 1])
        gt_xy, gt_ids, gt_head = gt_xy_all[g], gt.track_ids[g], gt_head_all[g]
        pr_xy: np.ndarray
        pr_ids: np.ndarray
        if pred is not None and pred_of_gt[f] >= 0:
            p = slice(pr_slices[pred_of_gt[f]], pr_slices[pred_of_gt[f] + 1])
            pr_xy, pr_ids = pr_xy_all[p], pred.track_ids[p]
        else:
            pr_xy, pr_ids = np.zeros((0, NUM_JOINTS, 2)), np.zeros(0, np.int64)
        polygons = gt.ignore_regions[f]
        if polygons:
            gt_xy, keep = _ignore(gt_xy, polygons)
            gt_xy, gt_ids, gt_head = gt_xy[keep], gt_ids[keep], gt_head[keep]
            pr_xy, keep = _ignore(pr_xy, polygons)
            pr_xy, pr_ids = pr_xy[keep], pr_ids[keep]
        frames.append(KitFrame(gt_xy=gt_xy, gt_ids=gt_ids, gt_head=gt_head, pr_xy=pr_xy, pr_ids=pr_ids))
    return frames
