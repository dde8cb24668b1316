"""Training labels of the pairwise models (:mod:`baselines.pairwise`): candidates matched to the
train GT, and the same-frame and in-box pairs of matched candidates."""

from __future__ import annotations

import numpy as np

from .frame_pairs import same_frame_pairs

PCKH_THRESHOLD = 0.5


def match_candidates(evidence, gt) -> np.ndarray:
    """(C,) GT track id matched to each candidate, -1 when none (or its frame is unlabeled).

    A candidate of type j in frame f matches the GT person of that frame minimising
    ``d = ||x - gt_j|| / h`` over persons annotating j, when ``d <= 0.5``; h = 0.6 x head diagonal.
    """
    labels = np.full(evidence.cand_xy.shape[0], -1, dtype=np.int64)
    frame_of_image = {int(i): f for f, i in enumerate(gt.image_ids.tolist())}
    gt_frame_of = np.array([frame_of_image.get(int(i), -1) for i in evidence.image_ids.tolist()])
    hb = gt.head_boxes
    head = 0.6 * np.hypot(hb[:, 2] - hb[:, 0], hb[:, 3] - hb[:, 1])
    slices = gt.frame_slices()
    cand_starts = np.searchsorted(evidence.cand_frame, np.arange(evidence.image_ids.shape[0] + 1))
    for f in range(evidence.image_ids.shape[0]):
        g = gt_frame_of[f]
        lo, hi = cand_starts[f], cand_starts[f + 1]
        if g < 0 or hi == lo or not gt.is_labeled[g]:
            continue
        persons = np.arange(slices[g], slices[g + 1])
        if persons.size == 0:
            continue
        joints = evidence.cand_joint[lo:hi].astype(np.intp)
        gt_xy = gt.keypoints[persons][:, joints, :]  # (P, c, 2)
        dist = np.linalg.norm(gt_xy - evidence.cand_xy[lo:hi][None], axis=2) / head[persons][:, None]
        dist = np.where(np.isfinite(dist), dist, np.inf)
        best = np.argmin(dist, axis=0)
        ok = dist[best, np.arange(hi - lo)] <= PCKH_THRESHOLD
        labels[lo:hi] = np.where(ok, gt.track_ids[persons][best], -1)
    return labels


def _frame_pairs(cand_frame: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All pairs (a < b) of kept candidates sharing a frame."""
    idx = np.flatnonzero(keep)
    return same_frame_pairs(idx, cand_frame[idx])


def _in_box_candidates(evidence, usable: np.ndarray) -> list[np.ndarray]:
    """For each person box (score >= 0.5), the usable candidates of its frame inside it."""
    out = []
    starts = evidence.candidate_slices()
    for b in np.flatnonzero(evidence.box_score >= 0.5):
        f = int(evidence.box_frame[b])
        idx = np.arange(starts[f], starts[f + 1])
        idx = idx[usable[idx]]
        x1, y1, x2, y2 = evidence.box_xyxy[b]
        xy = evidence.cand_xy[idx]
        out.append(idx[(xy[:, 0] >= x1) & (xy[:, 0] <= x2) & (xy[:, 1] >= y1) & (xy[:, 1] <= y2)])
    return out


def _box_pair_labels(evidence, labels: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """Same-person labels of the pairs of usable candidates inside each person box (score >= 0.5)."""
    out = []
    for idx in _in_box_candidates(evidence, usable):
        i, j = np.triu_indices(idx.size, k=1)
        out.append(labels[idx[i]] == labels[idx[j]])
    return np.concatenate(out) if out else np.zeros(0, dtype=bool)
