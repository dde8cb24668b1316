"""Matching: per-frame (prediction, GT) pairs, normalised distances, the PCKh person assignment.

Everything is vectorised over all frames of a sequence at once: pairs are enumerated per frame
(prediction-major, GT-minor, i.e. poseval's loop order), so ties resolve as poseval resolves them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .joints import NUM_JOINTS
from .metrics.inputs import DetectionInput, TrackingInput
from .prepare import EvalPersons

THRESHOLD = 0.5  # PCKh@0.5: a joint is correct when d <= 0.5 head sizes


@dataclass(frozen=True, eq=False)
class FramePairs:
    """All (prediction, GT) person pairs sharing a frame, with per-joint distances."""

    pr: np.ndarray  # (Q,) prediction person index
    gt: np.ndarray  # (Q,) GT person index
    dist: np.ndarray  # (Q, 15) normalised distance, inf where either joint is missing


def frame_pairs(ep: EvalPersons) -> FramePairs:
    gt_start = np.searchsorted(ep.gt_frame, np.arange(ep.num_frames))
    pr_start = np.searchsorted(ep.pr_frame, np.arange(ep.num_frames))
    gt_n = ep.gt_count if ep.gt_count.size else np.zeros(0, np.intp)
    pairs_per_pred = gt_n[ep.pr_frame]  # each prediction pairs with every GT of its frame
    total = int(pairs_per_pred.sum())
    pr = np.repeat(np.arange(ep.pr_frame.size), pairs_per_pred)
    first = np.repeat(np.cumsum(pairs_per_pred) - pairs_per_pred, pairs_per_pred)
    gt = gt_start[ep.pr_frame[pr]] + (np.arange(total) - first)
    del pr_start
    dx = ep.pr_xy[pr, :, 0] - ep.gt_xy[gt, :, 0]
    dy = ep.pr_xy[pr, :, 1] - ep.gt_xy[gt, :, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.sqrt(dx * dx + dy * dy) / ep.gt_head[gt][:, None]
    valid = ep.pr_has[pr] & ep.gt_has[gt]
    dist = np.where(valid, dist, np.inf)
    return FramePairs(pr=pr.astype(np.intp), gt=gt.astype(np.intp), dist=dist)


def _first_max_per_group(group: np.ndarray, values: np.ndarray, num_groups: int) -> np.ndarray:
    """For items sorted by group, the index of the first maximal item of each group (-1 if empty)."""
    out = np.full(num_groups, -1, dtype=np.intp)
    if group.size == 0:
        return out
    best = np.full(num_groups, -np.inf)
    np.maximum.at(best, group, values)
    is_best = values == best[group]
    idx = np.flatnonzero(is_best)
    groups, first = np.unique(group[idx], return_index=True)
    out[groups] = idx[first]
    return out


def assign_persons(ep: EvalPersons, pairs: FramePairs, threshold: float = THRESHOLD) -> np.ndarray:
    """poseval's PCKh person assignment: for each prediction, its GT person or -1.

    pck[p, g] = (# joints of g with d <= 0.5) / (# annotated joints of g). Each prediction keeps
    only its best GT (ties to the lowest GT index); then each GT takes, among predictions that kept
    it, the one with the highest pck (ties to the lowest prediction index), none when that is 0.
    """
    matched_gt = np.full(ep.pr_frame.size, -1, dtype=np.intp)
    if pairs.pr.size == 0:
        return matched_gt
    n_gt_joints = ep.gt_has.sum(axis=1)
    hits = np.count_nonzero(pairs.dist <= threshold, axis=1).astype(np.float64)
    denom = n_gt_joints[pairs.gt]
    pck = np.where(denom > 0, hits / np.maximum(denom, 1), hits)
    best_pair_of_pred = _first_max_per_group(pairs.pr, pck, ep.pr_frame.size)
    kept = best_pair_of_pred[best_pair_of_pred >= 0]
    kept = kept[pck[kept] > 0]
    if kept.size == 0:
        return matched_gt
    # Among kept pairs, per GT: highest pck, then lowest prediction index.
    order = np.lexsort((pairs.pr[kept], -pck[kept], pairs.gt[kept]))
    kept = kept[order]
    gts, first = np.unique(pairs.gt[kept], return_index=True)
    winners = kept[first]
    matched_gt[pairs.pr[winners]] = gts
    return matched_gt


def detection_input(
    ep: EvalPersons, pairs: FramePairs, matched_gt: np.ndarray, *, occlusion_aware: bool = False, threshold: float = THRESHOLD
) -> DetectionInput:
    """Scored predicted joints with TP labels, and GT joint counts, for AP.

    A predicted joint is a TP when its person is matched to a GT person whose joint lies within
    the threshold. Occlusion-aware: occluded GT joints left unpredicted by their matched
    prediction (or whose person is unmatched) do not count as GT.
    """
    tp = np.zeros((ep.pr_frame.size, NUM_JOINTS), dtype=bool)
    # Locate the pair (p, matched_gt[p]); pairs are prediction-major, GT-minor in-frame.
    matched, pair_index = matched_pairs(ep, pairs, matched_gt)
    if matched.size:
        tp[matched] = pairs.dist[pair_index] <= threshold
    person, joint = np.nonzero(ep.pr_has)  # prediction-major order, as poseval appends
    gt_has = ep.gt_has
    if occlusion_aware:
        predicted_for_gt = np.zeros_like(gt_has)
        if matched.size:
            predicted_for_gt[matched_gt[matched]] = ep.pr_has[matched]
        gt_has = gt_has & ~(ep.gt_occluded & ~predicted_for_gt)
    return DetectionInput(
        joint=joint.astype(np.intp),
        score=ep.pr_scores[person, joint],
        is_tp=tp[person, joint],
        num_gt=gt_has.sum(axis=0).astype(np.int64),
    )


def tracking_input(ep: EvalPersons, pairs: FramePairs, *, dummy_entries: bool, gate: float = THRESHOLD) -> TrackingInput:
    """Per-joint objects, hypotheses and pairs gated at ``gate`` over the tracking frames."""
    frame_ok = ep.tracking_frames.copy()
    dummy = 0
    if dummy_entries:
        empty = (ep.gt_count == 0) | (ep.pr_count == 0)
        dummy = int((empty & frame_ok).sum())
        frame_ok &= ~empty
    renumber = np.cumsum(frame_ok) - 1
    gt_rows = frame_ok[ep.gt_frame]
    pr_rows = frame_ok[ep.pr_frame]
    gt_entry = np.where(ep.gt_has & gt_rows[:, None], 0, -1)
    g_person, g_joint = np.nonzero(gt_entry == 0)
    gt_entry[g_person, g_joint] = np.arange(g_person.size)
    pr_entry = np.where(ep.pr_has & pr_rows[:, None], 0, -1)
    p_person, p_joint = np.nonzero(pr_entry == 0)
    pr_entry[p_person, p_joint] = np.arange(p_person.size)
    q, j = np.nonzero(pairs.dist <= gate)
    ge = gt_entry[pairs.gt[q], j]
    pe = pr_entry[pairs.pr[q], j]
    ok = (ge >= 0) & (pe >= 0)
    return TrackingInput(
        num_frames=int(frame_ok.sum()),
        gt_joint=g_joint.astype(np.intp),
        gt_frame=renumber[ep.gt_frame[g_person]].astype(np.intp),
        gt_id=ep.gt_ids[g_person],
        gt_occluded=ep.gt_occluded[g_person, g_joint],
        pred_joint=p_joint.astype(np.intp),
        pred_frame=renumber[ep.pr_frame[p_person]].astype(np.intp),
        pred_id=ep.pr_ids[p_person],
        pred_score=ep.pr_person_score[p_person],
        pair_gt=ge[ok].astype(np.intp),
        pair_pred=pe[ok].astype(np.intp),
        pair_dist=pairs.dist[q[ok], j[ok]],
        dummy_frames=dummy,
    )


def matched_pairs(ep: EvalPersons, pairs: FramePairs, matched_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(prediction index, pair index) of every matched prediction."""
    matched = np.flatnonzero(matched_gt >= 0)
    gt_start = np.searchsorted(ep.gt_frame, ep.pr_frame[matched])
    pair_start = np.searchsorted(pairs.pr, matched)
    return matched, pair_start + (matched_gt[matched] - gt_start)


def restrict(inp: TrackingInput, max_dist: float) -> TrackingInput:
    """The same input with only the pairs whose distance is at most ``max_dist``."""
    keep = inp.pair_dist <= max_dist
    if keep.all():
        return inp
    return replace(inp, pair_gt=inp.pair_gt[keep], pair_pred=inp.pair_pred[keep], pair_dist=inp.pair_dist[keep])


def filter_predictions(inp: TrackingInput, keep: np.ndarray) -> TrackingInput:
    """The input with only the prediction entries where ``keep`` (e.g. person score >= t)."""
    new_index = np.cumsum(keep) - 1
    pair_keep = keep[inp.pair_pred]
    return replace(
        inp,
        pred_joint=inp.pred_joint[keep], pred_frame=inp.pred_frame[keep], pred_id=inp.pred_id[keep],
        pred_score=inp.pred_score[keep],
        pair_gt=inp.pair_gt[pair_keep], pair_pred=new_index[inp.pair_pred[pair_keep]], pair_dist=inp.pair_dist[pair_keep],
    )
