"""CLEAR MOT per joint (MOTA, MOTP, precision, recall) with motmetrics' matching semantics.

Per joint, objects are GT track ids annotating the joint, hypotheses are predicted track ids
predicting it, pairs are gated at d <= 0.5. In every frame: (1) an object keeps the hypothesis
it was last matched to when that pair is still gated (objects in file order claim first);
(2) the rest are assigned for maximum cardinality, then minimum total distance; a match whose
hypothesis differs from the object's last one is a switch. Then, summed over sequences,

    MOTA = 1 - (misses + false positives + switches) / objects
    MOTP = 1 - sum(d over matches and switches) / (matches + switches)      (2017 definition)
    precision = (matches + switches) / (matches + switches + false positives)
    recall = (matches + switches) / objects

Speed: all sequences (and, for the score-threshold sweep, all thresholds) advance frame by frame
together, so the Python loop runs once per frame index. A pair whose GT entry and prediction entry
have no other pair in that frame ("simple") is always matched whatever the history; only the
remaining conflicting pairs go through steps (1) and (2), and only conflicting groups call the
assignment solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..joints import NUM_JOINTS
from .assignment import linear_sum_assignment  # SciPy imported on first use
from .inputs import TrackingInput
from .mergeable import Additive


@dataclass(frozen=True)
class MotCounts(Additive):
    """Per-row (sequence, or sequence x threshold), per-joint counts; ``matches`` includes switches."""

    objects: np.ndarray
    matches: np.ndarray
    misses: np.ndarray
    false_positives: np.ndarray
    switches: np.ndarray
    distance_sum: np.ndarray

    FIELDS = ("objects", "matches", "misses", "false_positives", "switches", "distance_sum")

    def total(self) -> MotCounts:
        return MotCounts(*(getattr(self, f).reshape(-1, NUM_JOINTS).sum(axis=0, keepdims=True) for f in self.FIELDS))


def _assign(obj: np.ndarray, hyp: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Indices of the pairs chosen by a maximum-cardinality, minimum-distance assignment."""
    rows, r_inv = np.unique(obj, return_inverse=True)
    cols, c_inv = np.unique(hyp, return_inverse=True)
    # Missing edges cost so much that any real edge is preferred (maximum cardinality), as
    # motmetrics' "expensive edges".
    big = 2.0 * min(rows.size, cols.size) * max(float(np.abs(dist).max()), 1.0) + 1.0
    cost = np.full((rows.size, cols.size), big)
    cost[r_inv, c_inv] = dist
    pair_at = np.full((rows.size, cols.size), -1, dtype=np.intp)
    pair_at[r_inv, c_inv] = np.arange(obj.size)
    ri, ci = linear_sum_assignment(cost)
    chosen = pair_at[ri, ci]
    return chosen[chosen >= 0]


@dataclass(frozen=True, eq=False)
class _Batch:
    """Inputs concatenated: entries keyed globally, pairs in global entry indices."""

    num_rows: int
    gt_row: np.ndarray  # (G,) input index of each GT entry
    gt_group: np.ndarray  # (G,) row * 15 + joint
    gt_obj: np.ndarray  # (G,) global object key (row, joint, track id)
    gt_frame: np.ndarray
    pr_group: np.ndarray
    pr_hyp: np.ndarray
    pr_score: np.ndarray
    pair_gt: np.ndarray
    pair_pr: np.ndarray
    pair_d: np.ndarray
    dummy: np.ndarray  # (rows,)
    num_obj: int
    num_hyp: int


def _local_keys(joint: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, int]:
    if ids.size == 0:
        return np.zeros(0, np.int64), 0
    uniq, inverse = np.unique(ids, return_inverse=True)
    return joint.astype(np.int64) * uniq.size + inverse.reshape(-1), NUM_JOINTS * uniq.size


def _concat(inputs: list[TrackingInput]) -> _Batch:
    S = len(inputs)
    gt_sizes = np.array([t.gt_joint.size for t in inputs], dtype=np.int64)
    pr_sizes = np.array([t.pred_joint.size for t in inputs], dtype=np.int64)
    gt_off = np.concatenate([[0], np.cumsum(gt_sizes)])
    pr_off = np.concatenate([[0], np.cumsum(pr_sizes)])
    obj_parts, hyp_parts, obj_total, hyp_total = [], [], 0, 0
    for t in inputs:
        keys, n = _local_keys(t.gt_joint, t.gt_id)
        obj_parts.append(keys + obj_total)
        obj_total += n
        keys, n = _local_keys(t.pred_joint, t.pred_id)
        hyp_parts.append(keys + hyp_total)
        hyp_total += n

    def cat(name, dtype):
        return np.concatenate([getattr(t, name) for t in inputs]).astype(dtype) if S else np.zeros(0, dtype)

    gt_row = np.repeat(np.arange(S), gt_sizes)
    pr_row = np.repeat(np.arange(S), pr_sizes)
    return _Batch(
        num_rows=S,
        gt_row=gt_row,
        gt_group=gt_row * NUM_JOINTS + cat("gt_joint", np.int64),
        gt_obj=np.concatenate(obj_parts) if S else np.zeros(0, np.int64),
        gt_frame=cat("gt_frame", np.int64),
        pr_group=pr_row * NUM_JOINTS + cat("pred_joint", np.int64),
        pr_hyp=np.concatenate(hyp_parts) if S else np.zeros(0, np.int64),
        pr_score=cat("pred_score", np.float64),
        pair_gt=np.concatenate([t.pair_gt + gt_off[s] for s, t in enumerate(inputs)]).astype(np.int64) if S else np.zeros(0, np.int64),
        pair_pr=np.concatenate([t.pair_pred + pr_off[s] for s, t in enumerate(inputs)]).astype(np.int64) if S else np.zeros(0, np.int64),
        pair_d=cat("pair_dist", np.float64),
        dummy=np.array([t.dummy_frames for t in inputs], dtype=np.int64),
        num_obj=obj_total,
        num_hyp=hyp_total,
    )


def _state_machine(t, grp, g, h, o, y, d, simple, num_obj) -> tuple[np.ndarray, np.ndarray]:
    """Run the frame-by-frame matching; returns per pair (chosen, is_switch).

    Arrays are per pair, sorted by (frame, group, GT entry): frame, group (for the solver), GT
    entry, prediction entry, object key, hypothesis key, distance, and whether the pair is simple
    (no other pair shares its entries).
    """
    n = t.size
    chosen = np.zeros(n, dtype=bool)
    is_switch = np.zeros(n, dtype=bool)
    if n == 0:
        return chosen, is_switch
    last_hyp = np.full(num_obj, -1, dtype=np.int64)
    simple_idx = np.flatnonzero(simple)
    hard_idx = np.flatnonzero(~simple)
    frames = np.arange(int(t.max()) + 2)
    s_bounds = np.searchsorted(t[simple_idx], frames)
    h_bounds = np.searchsorted(t[hard_idx], frames)
    for f in range(frames.size - 1):
        # Simple pairs: matched; a switch when the object's last hypothesis was another one.
        idx = simple_idx[s_bounds[f] : s_bounds[f + 1]]
        if idx.size:
            prev = last_hyp[o[idx]]
            is_switch[idx] = (prev >= 0) & (prev != y[idx])
            last_hyp[o[idx]] = y[idx]
            chosen[idx] = True
        idx = hard_idx[h_bounds[f] : h_bounds[f + 1]]
        if idx.size == 0:
            continue
        ug, g_loc = np.unique(g[idx], return_inverse=True)
        uh, h_loc = np.unique(h[idx], return_inverse=True)
        g_loc, h_loc = g_loc.reshape(-1), h_loc.reshape(-1)
        g_used = np.zeros(ug.size, bool)
        h_used = np.zeros(uh.size, bool)
        # (1) continue previous correspondences; the first object (file order) claiming a hyp wins
        cont = np.flatnonzero(last_hyp[o[idx]] == y[idx])
        if cont.size:
            _, first = np.unique(h_loc[cont], return_index=True)
            keep = cont[first]
            chosen[idx[keep]] = True
            g_used[g_loc[keep]] = True
            h_used[h_loc[keep]] = True
        # (2) the rest: isolated pairs directly, conflicting groups by the solver
        rest = np.flatnonzero(~g_used[g_loc] & ~h_used[h_loc])
        if rest.size == 0:
            continue
        g_cnt = np.bincount(g_loc[rest], minlength=ug.size)
        h_cnt = np.bincount(h_loc[rest], minlength=uh.size)
        alone = (g_cnt[g_loc[rest]] == 1) & (h_cnt[h_loc[rest]] == 1)
        picked = [rest[alone]]
        conflicted = rest[~alone]
        if conflicted.size:
            stars, general = _stars(conflicted, g_loc, h_loc, g_cnt, h_cnt, d[idx], ug.size, uh.size)
            picked.append(stars)
            if general.size:
                groups = grp[idx[general]]
                for value in np.unique(groups):
                    sub = general[groups == value]
                    picked.append(sub[_assign(g[idx[sub]], h[idx[sub]], d[idx[sub]])])
        new = idx[np.concatenate(picked)]
        prev = last_hyp[o[new]]
        is_switch[new] = (prev >= 0) & (prev != y[new])
        last_hyp[o[new]] = y[new]
        chosen[new] = True
    return chosen, is_switch


def _sorted_pairs(b: _Batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (GT entry, prediction entry, distance) sorted by (frame, group, GT entry)."""
    order = np.lexsort((b.pair_gt, b.gt_group[b.pair_gt], b.gt_frame[b.pair_gt]))
    return b.pair_gt[order], b.pair_pr[order], b.pair_d[order]


def _stars(pairs, g_loc, h_loc, g_cnt, h_cnt, dist, num_g, num_h) -> tuple[np.ndarray, np.ndarray]:
    """Solve star-shaped conflicts directly: one object whose hypotheses have no other object
    (or one hypothesis whose objects have no other hypothesis) takes its closest partner, which
    is the maximum-cardinality, minimum-distance choice. Returns (chosen pairs, pairs left for
    the solver)."""
    gl, hl = g_loc[pairs], h_loc[pairs]
    gc, hc = g_cnt[gl], h_cnt[hl]
    g_star = ~(np.bincount(gl, weights=hc != 1, minlength=num_g) > 0)[gl]
    h_star = ~(np.bincount(hl, weights=gc != 1, minlength=num_h) > 0)[hl]
    chosen: list[np.ndarray] = []
    for star, centre in ((g_star, gl), (h_star, hl)):
        members = pairs[star]
        if members.size:
            order = np.lexsort((np.arange(members.size), dist[members], centre[star]))
            first = np.ones(order.size, dtype=bool)
            first[1:] = centre[star][order][1:] != centre[star][order][:-1]
            chosen.append(members[order[first]])
    return (np.concatenate(chosen) if chosen else np.zeros(0, np.intp)), pairs[~g_star & ~h_star]


def _simple_pairs(pair_gt: np.ndarray, pair_pr: np.ndarray, num_gt: int, num_pr: int) -> np.ndarray:
    return (np.bincount(pair_gt, minlength=num_gt)[pair_gt] == 1) & (np.bincount(pair_pr, minlength=num_pr)[pair_pr] == 1)


def _counts(rows: int, grp, chosen, is_switch, d, objects, hyps, dummy) -> MotCounts:
    size = rows * NUM_JOINTS
    det = np.bincount(grp[chosen], minlength=size)
    sw = np.bincount(grp[is_switch], minlength=size)
    dsum = np.bincount(grp[chosen], weights=d[chosen], minlength=size)
    dummy = np.repeat(dummy, NUM_JOINTS)
    shape = (rows, NUM_JOINTS)
    return MotCounts(
        objects=(objects + dummy).reshape(shape).astype(np.float64),
        matches=det.reshape(shape).astype(np.float64),
        misses=(objects - det + dummy).reshape(shape).astype(np.float64),
        false_positives=(hyps - det + dummy).reshape(shape).astype(np.float64),
        switches=sw.reshape(shape).astype(np.float64),
        distance_sum=dsum.reshape(shape),
    )


def clear_mot(inputs: list[TrackingInput]) -> tuple[MotCounts, list[np.ndarray]]:
    """Counts per sequence and joint (S, 15), and per sequence a bool array: GT entry matched.

    Matching as in the module docstring (keep the last hypothesis while gated, then maximum
    cardinality, minimum distance); a match with another hypothesis than last time is a switch.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> counts, matched = clear_mot([inp])
    >>> counts.objects[0, 0], counts.matches[0, 0], counts.switches[0, 0], matched[0]
    (np.float64(2.0), np.float64(2.0), np.float64(1.0), array([ True,  True]))
    """
    b = _concat(inputs)
    G, H = b.gt_group.size, b.pr_group.size
    g, h, d = _sorted_pairs(b)
    simple = _simple_pairs(g, h, G, H)
    chosen, is_switch = _state_machine(
        b.gt_frame[g], b.gt_group[g], g, h, b.gt_obj[g], b.pr_hyp[h], d, simple, b.num_obj
    )
    size = b.num_rows * NUM_JOINTS
    counts = _counts(
        b.num_rows, b.gt_group[g], chosen, is_switch, d,
        np.bincount(b.gt_group, minlength=size), np.bincount(b.pr_group, minlength=size), b.dummy,
    )
    gt_matched = np.zeros(G, dtype=bool)
    gt_matched[g[chosen]] = True
    offsets = np.concatenate([[0], np.cumsum([t.gt_joint.size for t in inputs])])
    return counts, [gt_matched[offsets[s] : offsets[s + 1]] for s in range(len(inputs))]


def mota(objects, misses, false_positives, switches) -> np.ndarray:
    """Per-joint MOTA in percent, of counts of any shape (e.g. resamples x joints):

        MOTA = 100 (1 - (misses + false positives + switches) / objects),  NaN without objects

    >>> import numpy as np
    >>> mota(np.array([10.0, 0.0]), np.array([2.0, 0.0]), np.array([1.0, 3.0]), np.array([1.0, 0.0]))
    array([60., nan])
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        return 100 * (1.0 - (misses + switches + false_positives) / np.where(objects > 0, objects, np.nan))


def mot_metrics(counts: MotCounts) -> dict[str, np.ndarray]:
    """Per-joint MOTA, MOTP, precision, recall in percent from summed counts (poseval's rules:
    MOTA/recall NaN without objects, MOTP 0 without matches, precision NaN without hypotheses):

        MOTA = ``mota``,  MOTP = 100 (1 - sum d / matches),
        precision = 100 matches / (matches + FP),  recall = 100 matches / objects

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> values = mot_metrics(clear_mot([inp])[0])
    >>> float(values["mota"][0]), float(values["motp"][0]), float(values["recall"][0])
    (50.0, 85.0, 100.0)
    """
    total = counts.total()
    objects = total.objects[0]
    det = total.matches[0]
    fp = total.false_positives[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        num_obj = np.where(objects > 0, objects, np.nan)
        motp = np.where(det > 0, 100 * (1.0 - total.distance_sum[0] / np.where(det > 0, det, 1)), 0.0)
        precision = 100 * (det / np.where(det + fp > 0, det + fp, np.nan))
        recall = 100 * (det / num_obj)
    mota_values = mota(objects, total.misses[0], fp, total.switches[0])
    return {"mota": mota_values, "motp": motp, "precision": precision, "recall": recall}
