"""CLEAR MOT at every person-score threshold in one pass (the MOTA-vs-threshold sweep): the
matching of :mod:`.clear_mot` with only the predictions whose person score passes each threshold."""

from __future__ import annotations

import numpy as np

from ..joints import NUM_JOINTS
from .clear_mot import MotCounts, _concat, _simple_pairs, _sorted_pairs, _state_machine
from .inputs import TrackingInput


def _threshold_bins(scores: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Number of thresholds each score passes (score >= t); NaN passes all of them."""
    bins = np.searchsorted(thresholds, scores, side="right")
    return np.where(np.isnan(scores), thresholds.size, bins)


def _passing_counts(group: np.ndarray, bins: np.ndarray, size: int, K: int, weights=None) -> np.ndarray:
    """(size, K): per group, the (weighted) number of items passing each threshold."""
    hist = np.bincount(group * (K + 1) + bins, weights=weights, minlength=size * (K + 1)).reshape(size, K + 1)
    if weights is not None:
        hist = hist.astype(np.float64)  # bincount of an empty input is integer even with weights
    passing = np.cumsum(hist[:, ::-1], axis=1)[:, ::-1]  # items with bin >= k
    return passing[:, 1:]  # bin >= k + 1  <=>  score >= thresholds[k]


def clear_mot_sweep(inputs: list[TrackingInput], thresholds: np.ndarray) -> MotCounts:
    """Counts (S, K, 15) with only the predictions whose person score is >= each threshold.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> sweep = clear_mot_sweep([inp], np.array([0.0, 0.5]))  # the second prediction scores 0.4
    >>> sweep.matches[0, :, 0], sweep.switches[0, :, 0]
    (array([2., 1.]), array([1., 0.]))

    A prediction without a score (NaN) is kept at every threshold. Matching state is per
    object, and objects interact only through conflicting pairs of a frame, so objects that never
    have a conflicting pair ("clean") are solved in closed form: each of their pairs is matched
    whenever its prediction passes the threshold, and a switch happens where the hypothesis differs
    from the one of the object's previous passing pair. Only objects with a conflicting pair run
    the state machine, all thresholds together.
    """
    thresholds = np.asarray(thresholds, dtype=np.float64)
    K = thresholds.size
    b = _concat(inputs)
    S = b.num_rows
    size = S * NUM_JOINTS
    G, H = b.gt_group.size, b.pr_group.size
    g, h, d = _sorted_pairs(b)
    simple = _simple_pairs(g, h, G, H)
    o, y = b.gt_obj[g], b.pr_hyp[h]
    grp = b.gt_group[g]
    bins = _threshold_bins(b.pr_score[h], thresholds)

    # Matches and distance sums of every passing pair, then switches from the closed form
    # (clean objects) and from the state machine (objects with a conflict).
    hard_obj = np.zeros(max(b.num_obj, 1), dtype=bool)
    hard_obj[o[~simple]] = True
    hard = hard_obj[o]
    clean = np.flatnonzero(~hard)
    detections = _passing_counts(grp[clean], bins[clean], size, K)
    dist_sum = _passing_counts(grp[clean], bins[clean], size, K, weights=d[clean])
    switches = _clean_switches(o[clean], y[clean], b.gt_frame[g[clean]], grp[clean], bins[clean], size, K)

    hi = np.flatnonzero(hard)
    if hi.size:
        keep = bins[hi][:, None] > np.arange(K)[None, :]  # (M_hard, K), pair-major: order kept
        p_idx, k_idx = np.nonzero(keep)
        pi = hi[p_idx]
        run_grp = (b.gt_row[g[pi]] * K + k_idx) * NUM_JOINTS + grp[pi] % NUM_JOINTS
        chosen, is_switch = _state_machine(
            b.gt_frame[g[pi]], run_grp, k_idx * G + g[pi], k_idx * H + h[pi], k_idx * b.num_obj + o[pi],
            k_idx * b.num_hyp + y[pi], d[pi], simple[pi], K * b.num_obj,
        )
        # run_grp = (row * K + k) * 15 + joint  ->  (row * 15 + joint, k)
        cell = (run_grp // (K * NUM_JOINTS)) * NUM_JOINTS + run_grp % NUM_JOINTS
        flat = cell * K + k_idx
        detections += np.bincount(flat[chosen], minlength=size * K).reshape(size, K)
        dist_sum += np.bincount(flat[chosen], weights=d[pi][chosen], minlength=size * K).reshape(size, K)
        switches += np.bincount(flat[is_switch], minlength=size * K).reshape(size, K)

    objects = np.repeat(np.bincount(b.gt_group, minlength=size)[:, None], K, axis=1)
    hyps = _passing_counts(b.pr_group, _threshold_bins(b.pr_score, thresholds), size, K)
    dummy = np.repeat(b.dummy, NUM_JOINTS)[:, None]

    def shaped(a):
        return a.reshape(S, NUM_JOINTS, K).transpose(0, 2, 1).astype(np.float64)

    return MotCounts(
        objects=shaped(objects + dummy),
        matches=shaped(detections),
        misses=shaped(objects - detections + dummy),
        false_positives=shaped(hyps - detections + dummy),
        switches=shaped(switches),
        distance_sum=shaped(dist_sum),
    )


def _clean_switches(o, y, frame, grp, bins, size: int, K: int) -> np.ndarray:
    """(size, K) switches of conflict-free objects at every threshold, in closed form.

    Per object, consecutive pairs with the same hypothesis form runs; a run passes threshold k
    when its best pair does. A passing run is a switch when the previous passing run of the same
    object has another hypothesis.
    """
    out = np.zeros((size, K), dtype=np.int64)
    if o.size == 0:
        return out
    order = np.lexsort((frame, o))
    o, y, grp, bins = o[order], y[order], grp[order], bins[order]
    new_run = np.ones(o.size, dtype=bool)
    new_run[1:] = (o[1:] != o[:-1]) | (y[1:] != y[:-1])
    starts = np.flatnonzero(new_run)
    run_best = np.maximum.reduceat(bins, starts)
    run_obj, run_hyp, run_grp = o[starts], y[starts], grp[starts]
    R = starts.size
    first_of_obj = np.ones(R, dtype=bool)
    first_of_obj[1:] = run_obj[1:] != run_obj[:-1]
    obj_start = np.maximum.accumulate(np.where(first_of_obj, np.arange(R), 0))
    passing = run_best[:, None] > np.arange(K)[None, :]  # (R, K)
    marks = np.where(passing, np.arange(R)[:, None], -1)
    marks = np.maximum(marks, (obj_start - 1)[:, None])  # never look into the previous object
    last = np.maximum.accumulate(marks, axis=0)
    prev = np.vstack([np.full((1, K), -1), last[:-1]])  # last passing run before r (any object)
    valid = (prev >= obj_start[:, None]) & passing
    switch = valid & (run_hyp[np.maximum(prev, 0)] != run_hyp[:, None])
    r_idx, k_idx = np.nonzero(switch)
    np.add.at(out, (run_grp[r_idx], k_idx), 1)
    return out
