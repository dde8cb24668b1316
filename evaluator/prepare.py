"""Protocol-specific preparation: which frames are evaluated, which persons and joints count.

Turns a (GT sequence, prediction sequence) pair into :class:`EvalPersons`, flat arrays over the
persons of the evaluated frames, after frame alignment, ignore regions and the protocol's GT and
person rules. Matching and metrics start from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import head_sizes, strictly_inside
from .joints import NUM_JOINTS
from .metrics.exact_mean import nan_row_mean
from .model import OCCLUDED, Sequence
from .protocols import Protocol


@dataclass(frozen=True, eq=False)
class EvalPersons:
    """Persons of one sequence's evaluated frames (E of them, renumbered 0..E-1 in time order)."""

    name: str
    num_frames: int
    image_ids: np.ndarray  # (E,) GT image id of each evaluated frame
    tracking_frames: np.ndarray  # (E,) bool, frame takes part in tracking metrics
    gt_frame: np.ndarray  # (G,) intp
    gt_ids: np.ndarray  # (G,) int64
    gt_xy: np.ndarray  # (G, 15, 2)
    gt_has: np.ndarray  # (G, 15) bool, joint annotated
    gt_occluded: np.ndarray  # (G, 15) bool, annotated and flagged occluded
    gt_head: np.ndarray  # (G,) head size h
    pr_frame: np.ndarray  # (P,) intp
    pr_ids: np.ndarray  # (P,) int64
    pr_xy: np.ndarray  # (P, 15, 2)
    pr_has: np.ndarray  # (P, 15) bool, joint predicted
    pr_scores: np.ndarray  # (P, 15) joint confidences (protocol's fallback where missing)
    pr_person_score: np.ndarray  # (P,) person confidence: ``score``, else mean joint score
    gt_count: np.ndarray  # (E,) GT persons per frame as the protocol counts them
    pr_count: np.ndarray  # (E,) predicted persons per frame as the protocol counts them


def align_frames(gt: Sequence, pred: Sequence, by: str) -> tuple[np.ndarray, str]:
    """For each GT frame, the index of its prediction frame (-1 where none), and the key used.

    ``by="position"`` pairs the n-th frames; ``by="image"`` pairs equal image ids, else equal
    frame ids, else equal file names — the first key under which every prediction frame finds
    its GT frame.
    """
    if by == "position":
        out = np.full(gt.num_frames, -1, dtype=np.intp)
        n = min(gt.num_frames, pred.num_frames)
        out[:n] = np.arange(n)
        return out, "position"
    candidates = (
        ("image id", gt.image_ids.tolist(), pred.image_ids.tolist()),
        ("frame id", gt.frame_ids.tolist(), pred.frame_ids.tolist()),
        ("file name", list(gt.file_names), list(pred.file_names)),
    )
    best = None
    for key, gt_keys, pred_keys in candidates:
        where = {k: i for i, k in enumerate(pred_keys)}
        out = np.array([where.get(k, -1) for k in gt_keys], dtype=np.intp)
        if len(where) == len(pred_keys) and set(pred_keys) <= set(gt_keys):
            return out, key
        matched = int((out >= 0).sum())
        if best is None or matched > best[0]:
            best = (matched, out, key)
    assert best is not None  # candidates is not empty
    return best[1], best[2]


def prepare(gt: Sequence, pred: Sequence | None, protocol: Protocol) -> EvalPersons:
    # --- evaluated GT frames
    if protocol.evaluated_frames == "gt_persons":
        frames = np.unique(gt.person_frame)
    else:
        frames = np.flatnonzero(gt.is_labeled)
    num_frames = frames.size
    eval_index = np.full(gt.num_frames, -1, dtype=np.intp)
    eval_index[frames] = np.arange(num_frames)

    # --- GT persons of evaluated frames
    g_sel = np.flatnonzero(eval_index[gt.person_frame] >= 0)
    gt_frame = eval_index[gt.person_frame[g_sel]]
    gt_xy = gt.keypoints[g_sel]
    gt_has = ~np.isnan(gt_xy[:, :, 0])
    if protocol.gt_annotated == "flag":
        gt_has &= gt.visibility[g_sel] > 0
    gt_occluded = gt_has & (gt.visibility[g_sel] == OCCLUDED) & gt.has_occlusion_flags

    # --- predicted persons of aligned frames
    if pred is not None:
        pred_of_gt, _ = align_frames(gt, pred, protocol.align_by)
        gt_of_pred = np.full(pred.num_frames, -1, dtype=np.intp)
        valid = pred_of_gt[frames] >= 0
        gt_of_pred[pred_of_gt[frames][valid]] = np.arange(num_frames)[valid]
        p_sel = np.flatnonzero(gt_of_pred[pred.person_frame] >= 0)
        pr_frame = gt_of_pred[pred.person_frame[p_sel]]
        pr_xy = pred.keypoints[p_sel]
        pr_scores = pred.joint_scores[p_sel]
        pr_ids = pred.track_ids[p_sel]
        pr_given_score = pred.person_scores[p_sel]
    else:
        pr_frame = np.zeros(0, np.intp)
        pr_xy = np.zeros((0, NUM_JOINTS, 2))
        pr_scores = np.zeros((0, NUM_JOINTS))
        pr_ids = np.zeros(0, np.int64)
        pr_given_score = np.zeros(0)
    pr_has = ~np.isnan(pr_xy[:, :, 0])

    # --- ignore regions of the GT frames remove GT and predicted joints strictly inside them
    gt_keep = np.ones(g_sel.size, bool)
    pr_keep = np.ones(pr_frame.size, bool)
    for e, f in enumerate(frames):
        polygons = gt.ignore_regions[f]
        if not polygons:
            continue
        for has, xy, keep, frame_of in ((gt_has, gt_xy, gt_keep, gt_frame), (pr_has, pr_xy, pr_keep, pr_frame)):
            rows = np.flatnonzero(frame_of == e)
            if rows.size == 0:
                continue
            points = xy[rows].reshape(-1, 2)
            inside = np.zeros(points.shape[0], bool)
            for polygon in polygons:
                inside |= strictly_inside(points, polygon)
            has[rows] &= ~inside.reshape(rows.size, NUM_JOINTS)
            # poseval drops persons left without points in frames that have ignore regions.
            keep[rows] &= has[rows].any(axis=1)
    if protocol.drop_empty_persons:
        gt_keep &= gt_has.any(axis=1)
        pr_keep &= pr_has.any(axis=1)

    gt_heads = head_sizes(gt.head_boxes[g_sel])
    scores = np.where(np.isnan(pr_scores), protocol.missing_score, pr_scores)
    # Exact mean: a person whose every joint scores t passes the sweep's threshold t (issue 16.7).
    mean_joint = nan_row_mean(np.where(pr_has, pr_scores, np.nan))
    person_score = np.where(np.isnan(pr_given_score), mean_joint, pr_given_score)

    # Prediction frames may come in another order than the GT's: sort persons by evaluated frame.
    pr_order = np.flatnonzero(pr_keep)[np.argsort(pr_frame[pr_keep], kind="stable")]
    gt_frame, pr_frame = gt_frame[gt_keep], pr_frame[pr_order]
    tracking = np.ones(num_frames, bool)
    if protocol.skip_last_tracking_frame and num_frames:
        tracking[-1] = False
    return EvalPersons(
        name=gt.name,
        num_frames=num_frames,
        image_ids=gt.image_ids[frames],
        tracking_frames=tracking,
        gt_frame=gt_frame,
        gt_ids=gt.track_ids[g_sel][gt_keep],
        gt_xy=gt_xy[gt_keep],
        gt_has=gt_has[gt_keep],
        gt_occluded=gt_occluded[gt_keep] & gt_has[gt_keep],
        gt_head=gt_heads[gt_keep],
        pr_frame=pr_frame,
        pr_ids=pr_ids[pr_order],
        pr_xy=pr_xy[pr_order],
        pr_has=pr_has[pr_order],
        pr_scores=scores[pr_order],
        pr_person_score=person_score[pr_order],
        gt_count=np.bincount(gt_frame, minlength=num_frames),
        pr_count=np.bincount(pr_frame, minlength=num_frames),
    )
